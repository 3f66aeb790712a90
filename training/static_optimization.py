"""Muscle activations by OpenSim static optimisation (the optional `opensim` extra).

Set-up (REFERENCE §4; the worked example in ../shared/data/reference/static_optimization_*):
ground reaction forces on both calcanei (estimated, or measured force plates), six pelvis
residual actuators (optimal force 100), weak reserve actuators (optimal force 1) on the leg
coordinates, the model's lumbar and arm actuators raised to 250. AnalyzeTool runs
StaticOptimization over the rep.

Muscle physiology: with OpenSim's default (force-length-velocity on) the vasti saturate at the
bottom of deep squats and come out far above OpenCap's muscle-driven simulations; with
`use_muscle_physiology=False` (activation-squared cost, no force-length-velocity) the amplitudes
matched OpenCap's (peak vastus medialis 0.43 vs 0.42, median R^2 0.69 over 16 key muscles). The
paper's activation bands are in OpenCap's units, so physiology *off* is the default here.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bige.runtime.coordinates import MUSCLES
from bige.runtime.errors import BigeError, require
from bige.runtime.motion import Motion
from bige.runtime.motion_io import read_table, write_motion
from bige.training.grf import GroundForces, write_grf

PELVIS = ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz")
RESERVED = tuple(f"{c}_{s}" for s in "rl" for c in ("hip_flexion", "hip_adduction", "hip_rotation",
                                                     "knee_angle", "ankle_angle", "subtalar_angle",
                                                     "mtp_angle"))


@dataclass(frozen=True)
class StaticOptimizationResult:
    time: np.ndarray                 # (T,)
    activations: np.ndarray          # (T, 80) in MUSCLES order
    residuals: dict[str, np.ndarray]  # pelvis residual forces/moments (N, N m), by coordinate
    reserves: dict[str, np.ndarray]  # reserve moments (N m), by coordinate
    seconds: float                   # wall time of the optimisation

    @property
    def peak_residual_force(self) -> float:
        return float(max(np.abs(self.residuals[c]).max() for c in PELVIS[3:]))

    @property
    def peak_residual_moment(self) -> float:
        return float(max(np.abs(self.residuals[c]).max() for c in PELVIS[:3]))

    @property
    def peak_reserve(self) -> float:
        return float(max(np.abs(v).max() for v in self.reserves.values()))


@contextlib.contextmanager
def _in_folder(folder: Path):  # type: ignore[no-untyped-def]
    """Run OpenSim in a scratch folder: its tools drop files in the working directory."""
    previous = Path.cwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(previous)


def _prepare_model(osim, model_path: Path, grf_file: Path, folder: Path):  # type: ignore[no-untyped-def]
    model = osim.Model(str(model_path))
    forces = model.getForceSet()
    for i in range(forces.getSize()):                     # the lumbar and arm actuators
        actuator = osim.CoordinateActuator.safeDownCast(forces.get(i))
        if actuator is not None:
            actuator.setOptimalForce(250.0)
    for coordinate, optimal in [(c, 100.0) for c in PELVIS] + [(c, 1.0) for c in RESERVED]:
        actuator = osim.CoordinateActuator(coordinate)
        prefix = "residual" if coordinate in PELVIS else "reserve"
        actuator.setName(f"{prefix}_{coordinate}")
        actuator.setOptimalForce(optimal)
        actuator.setMinControl(-np.inf)
        actuator.setMaxControl(np.inf)
        model.addForce(actuator)
    model.finalizeConnections()
    model_file = folder / "model.osim"
    model.printToXML(str(model_file))

    loads = osim.ExternalLoads()
    for side in "rl":
        force = osim.ExternalForce()
        force.setName(f"{side}_grf")
        force.set_applied_to_body(f"calcn_{side}")
        force.set_force_expressed_in_body("ground")
        force.set_point_expressed_in_body("ground")
        force.set_force_identifier(f"{side}_ground_force_v")
        force.set_point_identifier(f"{side}_ground_force_p")
        force.set_torque_identifier(f"{side}_ground_torque_")
        force.set_data_source_name(str(grf_file))
        loads.cloneAndAppend(force)
    loads.setDataFileName(str(grf_file))
    loads_file = folder / "loads.xml"
    loads.printToXML(str(loads_file))
    return model_file, loads_file


def static_optimization(
    motion: Motion,
    model_path: Path,
    forces: GroundForces,
    use_muscle_physiology: bool = False,
    lowpass_hz: float = 6.0,
) -> StaticOptimizationResult:
    """Activations (T, 80) for a motion with its ground reaction forces."""
    require("opensim", "opensim")
    import opensim as osim

    with tempfile.TemporaryDirectory(prefix="bige_so_") as scratch:
        folder = Path(scratch)
        kinematics = write_motion(motion.with_(extras={}), folder / "motion.mot")
        grf_file = write_grf(forces, folder / "grf.mot")
        model_file, loads_file = _prepare_model(osim, Path(model_path).resolve(), grf_file, folder)

        tool = osim.AnalyzeTool()
        tool.setName("so")
        tool.setModelFilename(str(model_file))
        tool.setCoordinatesFileName(str(kinematics))
        tool.setExternalLoadsFileName(str(loads_file))
        tool.setLowpassCutoffFrequency(lowpass_hz)
        tool.setInitialTime(float(motion.time[0]))
        tool.setFinalTime(float(motion.time[-1]))
        tool.setResultsDir(str(folder))
        tool.setReplaceForceSet(False)
        analysis = osim.StaticOptimization()
        analysis.setUseMusclePhysiology(use_muscle_physiology)
        analysis.setActivationExponent(2.0)
        analysis.setStartTime(float(motion.time[0]))
        analysis.setEndTime(float(motion.time[-1]))
        tool.getAnalysisSet().cloneAndAppend(analysis)
        setup = folder / "setup.xml"
        tool.printToXML(str(setup))
        started = time.perf_counter()
        with _in_folder(folder):
            ok = osim.AnalyzeTool(str(setup)).run()
        seconds = time.perf_counter() - started
        result_file = folder / "so_StaticOptimization_activation.sto"
        if not ok or not result_file.exists():
            raise BigeError(f"OpenSim static optimisation failed for {motion.name or 'the motion'}")
        table = read_table(result_file)

    activations = np.column_stack([table.column(m) for m in MUSCLES])
    controls = {label: table.column(label) for label in table.labels[1:]}
    residuals = {c: controls[f"residual_{c}"] * 100.0 for c in PELVIS}
    reserves = {c: controls[f"reserve_{c}"] * 1.0 for c in RESERVED}
    return StaticOptimizationResult(table.data[:, 0], activations, residuals, reserves, seconds)


def moco_inverse(
    motion: Motion, model_path: Path, forces: GroundForces, mesh_interval: float = 0.02,
    tolerance: float = 1e-2, max_iterations: int = 1500,
) -> tuple[np.ndarray, np.ndarray, float]:
    """MocoInverse (CasADi, bundled in OpenSim's wheel) with the same model, actuators and forces:
    DeGroote-Fregly muscles without tendon compliance or passive fibre forces, activations
    solved over the whole motion at once. Returns (time, activations (T, 80), wall seconds).
    Minutes per rep: a cross-check of static optimisation, not a replacement."""
    require("opensim", "opensim")
    import opensim as osim

    with tempfile.TemporaryDirectory(prefix="bige_moco_") as scratch:
        folder = Path(scratch)
        # radians: Moco's TableProcessor does not convert degrees unless asked (and would then
        # convert the patella columns too)
        kinematics = write_motion(motion.with_(extras={}), folder / "motion.mot", in_degrees=False)
        grf_file = write_grf(forces, folder / "grf.mot")
        model_file, loads_file = _prepare_model(osim, Path(model_path).resolve(), grf_file, folder)
        processor = osim.ModelProcessor(str(model_file))
        processor.append(osim.ModOpAddExternalLoads(str(loads_file)))
        processor.append(osim.ModOpIgnoreTendonCompliance())
        processor.append(osim.ModOpReplaceMusclesWithDeGrooteFregly2016())
        processor.append(osim.ModOpIgnorePassiveFiberForcesDGF())
        processor.append(osim.ModOpScaleActiveFiberForceCurveWidthDGF(1.5))
        inverse = osim.MocoInverse()
        inverse.setModel(processor)
        table = osim.TableProcessor(str(kinematics))
        table.append(osim.TabOpLowPassFilter(6.0))
        table.append(osim.TabOpUseAbsoluteStateNames())
        inverse.setKinematics(table)
        inverse.set_initial_time(float(motion.time[0]))
        inverse.set_final_time(float(motion.time[-1]))
        inverse.set_mesh_interval(mesh_interval)
        inverse.set_kinematics_allow_extra_columns(True)
        # the same cost as static optimisation (squared activations, not excitations), so the two
        # differ only by what they are asked to differ by: activation dynamics over the whole rep
        inverse.set_minimize_sum_squared_activations(True)
        # Ipopt's dual infeasibility stalls near 0.1-0.5 at Moco's default 1e-3 on this model (137
        # iterations, 52 minutes, no convergence); 1e-2 is well below the 0.1 being checked
        inverse.set_convergence_tolerance(tolerance)
        inverse.set_constraint_tolerance(1e-3)
        inverse.set_max_iterations(max_iterations)
        started = time.perf_counter()
        with _in_folder(folder):   # Moco drops delete_this_to_stop_optimization_*.txt here
            # keep the MocoInverseSolution alive: getMocoSolution() returns a reference into it,
            # and a temporary freed by Python left a dangling pointer (a segfault on first use)
            result = inverse.solve()
            solution = result.getMocoSolution()
        seconds = time.perf_counter() - started
        if not solution.success():
            raise BigeError(f"MocoInverse did not converge for {motion.name or 'the motion'}")
        states = solution.exportToStatesTable()
        labels = list(states.getColumnLabels())
        values = states.getMatrix().to_numpy()
        stamps = np.array(states.getIndependentColumn())
    activations = np.column_stack([values[:, labels.index(f"/forceset/{m}/activation")] for m in MUSCLES])
    return stamps, activations, seconds
