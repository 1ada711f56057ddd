"""Report figures of ``legfoot process`` (thesis figures 6.2-6.17 layout), via ``report``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..pipeline import ProcessResult
from .process_spatiotemporal import write_spatiotemporal_page
from .report import write_report


def write_process_report(result: ProcessResult, out_dir: Path, reference: dict | None = None) -> list[Path]:
    """Angles, GRF (body weights), moments (N·m/kg) and reaction forces on the gait-cycle axis,
    mean ± SD over the strides. Kinetic curves only where the frames have kinetics (NaN
    elsewhere, so strides whose stance was off the plates drop out of the kinetic panels)."""
    strides = [(s.start_s, s.end_s) for s in result.strides]
    toe_off = [100.0 * s.stance_fraction for s in result.strides] or None
    valid = result.valid[:, None]
    moments = np.where(valid, result.kinetics.joint_moments, np.nan)
    grf = np.where(valid & result.load.contact[:, None], result.load.force_n, np.where(valid, 0.0, np.nan))
    reactions = np.where(result.valid[:, None, None], result.kinetics.reaction_forces, np.nan)
    title = f"{Path(result.source).name}, {result.side} leg"
    first = write_spatiotemporal_page(result, out_dir)  # the first page: spatiotemporal parameters
    import warnings
    with warnings.catch_warnings():  # strides without force-plate stance drop out of the kinetic panels by design
        warnings.simplefilter("ignore", RuntimeWarning)
        return [first] + write_report(out_dir, time_s=result.time_s, strides=strides, toe_off_pct=toe_off,
                            body_mass_kg=result.calibration.anthropometry.subject.mass_kg, side=result.side,
                            angles_rad=result.drivers.angles, moments_nm=moments, grf_n=grf,
                            reaction_forces_n=reactions, title=title, reference=reference)
