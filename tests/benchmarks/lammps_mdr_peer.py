r"""Peer run of the elasto-plastic contact laws with LAMMPS's MDR model (issue 25, item 4).

LAMMPS (PyPI wheel ``lammps`` with ``mpich``) has an elastic-perfectly plastic contact model,
``mdr`` of ``pair_style granular`` (Zunker & Kamrin 2024, J. Mech. Phys. Solids 183, 105492
and 105493).  This script runs it on two cases that compax also models:

1. **A single sphere between two rigid platens** (simple compression, SC, thesis Ch. 3.3):
   the platens approach the centre at equal, constant speeds up to a total approach
   :math:`\gamma = 2\delta` (:math:`\delta` per platen), then retract until the force
   vanishes.  The MDR force is printed beside :class:`contact.PlasticContactLaw`'s
   semi-mechanistic law for SC (Eqs 3.16-3.53), the similarity solution (Eqs 3.4-3.8,
   3.14) and the Hertz force (Eq. 1.1), at fixed :math:`\gamma/2R`, with the residual
   approach after unloading.  In compax's convention a platen is the symmetry plane of the
   mirror pair (*R*, *R*): a platen displacement :math:`\delta` is the pair approach
   :math:`2\delta`, so the SC sphere with platen approach :math:`\gamma` is the pair at
   :math:`\gamma_\mathrm{pair} = \gamma` and carries the pair force *P* on each platen.
2. **Die compaction** of the packing that compax compacts (built by
   :func:`contact.packing.random_packing` as in ``lammps_peer.py``): a slow top punch in a
   rigid cylindrical die loads to a target relative density and unloads to zero punch force.
   Without friction or adhesion the compact keeps expanding behind the retracting punch
   with a small force, so the state where the punch pressure falls to 1 % of its maximum is
   reported beside the zero-force state.
   ``--compax`` adds compax's elasto-plastic die compaction of the same packing
   (:func:`compax_plastic_die_compaction`) and the wall-time ratio.

Run ``python tests/benchmarks/lammps_mdr_peer.py`` (both cases, material A), ``--case sc``
or ``--case die``, ``--material B``, ``--n 500``, ``--target 0.9``, ``--speed-check`` (repeat
at half the platen or punch speed).  The last line printed is a one-line summary.

Units
-----
As ``lammps_peer.py``: compax works in mm, N, MPa; LAMMPS runs with ``units si``.

Materials
---------
Two simple-compression materials of Table 3.2 (space-filling design of Table 3.1), a low and
a high :math:`E/\sigma_y`: **A** :math:`E = 20639.45` MPa, :math:`\nu = 0.2993`,
:math:`\sigma_y = 148.54` MPa (:math:`E/\sigma_y = 138.95`) and **B** :math:`E = 114577.91`
MPa, :math:`\nu = 0.3579`, :math:`\sigma_y = 76.34` MPa (:math:`E/\sigma_y = 1500.97`, the
material of the thesis's parameter study, :math:`\lambda = 1721.55`).  MDR's yield stress *Y*
is :math:`\sigma_y`.

MDR settings
------------
``pair_coeff * * mdr E nu Y gamma psi_b eta_n0 tangential linear_nohistory 0 0 damping mdr 1``
with no adhesion (:math:`\Delta\gamma = 0`), the bulk-response trigger
:math:`\psi_b = 0.5` (the value of LAMMPS's examples) and the normal damping
:math:`\eta_n = \eta_{n0}\sqrt{m_\mathrm{eff} k}` (``damping mdr 1``); no friction.  MDR
needs ``atom_style sphere 1`` (it enlarges the apparent radius of a plastically deformed
sphere, so that its volume is kept), ``newton off`` and ``comm_modify vel yes``; its walls
are ``fix wall/gran/region`` only (rigid, with the same E, ν, Y, ψ_b and η_n0), so the
bottom punch is a plane region.  The time step is
:math:`\Delta t = f\sqrt{m/(\kappa R_\mathrm{min})}`, :math:`\kappa = E/(3(1-2\nu))`, with
LAMMPS's "conservative" :math:`f = 0.08` for the single sphere and half of it for die
compaction.

Why the laws differ
-------------------
Agreement is evidence, not a requirement: they are different laws.

* MDR reduces each contact to a rigid flat pressing a sphere of its own radius (the method of
  dimensionality reduction), with a yield onset from a fit to FE, an ideally plastic mean
  pressure afterwards, an apparent radius that grows with the plastic volume displaced by
  *all* the sphere's contacts, and a bulk elastic term switched on when the free surface left
  falls below :math:`\psi_b` of the total (built for high relative density).  A pair contact
  is split at its contact plane into two such half contacts.
* The semi-mechanistic law is a curve fitted to FE of one sphere in the chosen
  configuration (SC: two rigid plates; the hardness falls from the elastic regime through a
  maximum to a minimum, Eqs 3.20-3.45), applied to every contact of a packing with one
  curve.  The similarity solution is its rigid-plastic, small-strain limit (*P* linear in
  :math:`\gamma`, no softening).
* Unloading: compax uses Mesarovic & Johnson's elastic contact of the flattened sphere
  (:class:`contact.PlasticContactLaw`); MDR unloads along its own elastic branch of the
  flattened contact with the apparent radius it has reached.
* Die compaction: MDR's bulk term and the coupling of contacts through the apparent radius
  act at high density, where a per-contact law of one configuration has only its fitted
  curve.

What the SC comparison shows: at small approach the semi-mechanistic force is above MDR's
(its fitted contact radius is :math:`\mathcal{D}_1` times Hertz's, Eq. 3.17), at large
approach below it (the SC hardness falls towards its minimum while MDR keeps an ideally
plastic mean pressure on a contact whose apparent radius grows); the similarity solution,
without elastic regime or softening, is well above both, and Hertz's force far above once the
sphere yields.  MDR springs back less than the Mesarovic-Johnson branch of the same maximum:
its unloading is stiffer.

The figures measured are in ``docs/packing-solver.md`` ("Peer run: LAMMPS MDR").
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lammps_peer import (  # noqa: E402
    M_PER_MM,
    PA_PER_MPA,
    lammps_command,
    load_packing,
    save_packing,
    write_data,
)

#: Table 3.2 simple-compression materials: E (MPa), nu, sigma_y (MPa)
MATERIALS = {
    "A": (20639.45, 0.2993, 148.54),
    "B": (114577.91, 0.3579, 76.34),
}
SC_REPORT = (0.01, 0.02, 0.05, 0.1, 0.2, 0.3)
DIE_REPORT = (0.70, 0.75, 0.80, 0.85, 0.90)

__all__ = [
    "DIE_REPORT",
    "MATERIALS",
    "SC_REPORT",
    "at_densities",
    "compax_plastic_die_compaction",
    "compax_single_sphere",
    "main",
    "mdr_coefficients",
    "mdr_time_step",
    "run_die_compaction",
    "run_single_sphere",
    "unloaded_state",
]


# --------------------------------------------------------------------------- MDR set-up
def mdr_coefficients(E: float, nu: float, Y: float, psi_b: float, damping: float) -> str:
    """``pair_coeff`` / wall arguments of the frictionless, non-adhesive MDR model.

    Parameters
    ----------
    E, Y : float
        Young's modulus and yield stress, MPa (written in Pa).
    nu : float
        Poisson's ratio.
    psi_b : float
        Bulk-response trigger (free over total surface area of a sphere), in [0, 1].
    damping : float
        Normal damping coefficient :math:`\\eta_{n0}` of ``damping mdr 1``.
    """
    return (
        f"mdr {E * PA_PER_MPA:.10e} {nu} {Y * PA_PER_MPA:.10e} 0.0 {psi_b} {damping} "
        "tangential linear_nohistory 0 0 damping mdr 1"
    )


def mdr_time_step(R_min_mm: float, E: float, nu: float, density_kg_m3: float, factor=0.08):
    r"""Time step :math:`f\sqrt{m/(\kappa R_\mathrm{min})}` of the smallest sphere, s.

    :math:`\kappa = E/(3(1-2\nu))` is the bulk modulus (MPa); :math:`f = 0.08` is the
    conservative value of the LAMMPS documentation of ``mdr``: the bulk elastic response
    is the stiffest the model reaches.
    """
    R = R_min_mm * M_PER_MM
    kappa = E * PA_PER_MPA / (3.0 * (1.0 - 2.0 * nu))
    m = 4.0 / 3.0 * np.pi * R**3 * density_kg_m3
    return float(factor * np.sqrt(m / (kappa * R)))


def _run(script: str, work: Path, nprocs: int = 1, name: str = "in.mdr") -> tuple[str, float]:
    # LAMMPS's stdout and the CPU time (s) of its processes (the machine may be shared)
    (work / name).write_text(script)
    cmd = lammps_command(nprocs) + ["-in", name, "-log", "log.lammps", "-nocite"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run(cmd, cwd=work, capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        log = (work / "log.lammps").read_text() if (work / "log.lammps").exists() else ""
        tail = "\n".join((proc.stdout + proc.stderr + log).splitlines()[-20:])
        raise RuntimeError(f"LAMMPS failed (exit {proc.returncode}) in {work}:\n{tail}")
    return proc.stdout, cpu


def _marks(stdout: str) -> dict:
    # lines "MARK name value ..." printed by the input scripts
    out = {}
    for line in stdout.splitlines():
        if line.startswith("MARK "):
            parts = line.split()
            out[parts[1]] = [float(v) for v in parts[2:]]
    return out


# --------------------------------------------------------------------------- case 1: SC
def run_single_sphere(
    E: float,
    nu: float,
    Y: float,
    R: float,
    *,
    gamma_max: float = 0.3,
    steps: int = 20000,
    unloading_steps: int | None = None,
    psi_b: float = 0.5,
    damping: float = 0.5,
    speed_factor: float = 1.0,
    particle_density: float = 1000.0,
) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    r"""Compress one MDR sphere between two rigid platens (SC), then unload.

    Parameters
    ----------
    E, Y : float
        Young's modulus and yield stress, MPa.
    nu : float
        Poisson's ratio.
    R : float
        Sphere radius, mm.
    gamma_max : float
        Largest total approach of the platens over the diameter, :math:`\gamma/2R`.
    steps : int
        Time steps of the loading; the platen speed is
        :math:`\gamma_\mathrm{max}/(2\,\mathrm{steps}\,\Delta t)` each (``speed_factor``
        scales it by changing the time step count).
    unloading_steps : int, optional
        Largest number of unloading steps at the same speed (default ``steps``); the run
        stops at the first step with no platen force.
    psi_b, damping : float
        MDR bulk-response trigger and normal damping :math:`\eta_{n0}`.
    speed_factor : float
        Platen speed relative to the default (0.5 doubles the steps).
    particle_density : float
        Sphere density, kg/m³; with the centre fixed it only enters the damping.

    Returns
    -------
    loading, unloading : pandas.DataFrame
        ``gamma_mm`` (total platen approach :math:`2\delta`), ``gamma_over_2R``,
        ``force_N`` (mean of the two platen forces), ``apparent_radius_mm``.
    info : dict
        ``residual_gamma_mm`` (approach at which the force vanished on unloading),
        ``platen_speed_m_s``, ``time_step_s``, ``wall_time_s``, ``cpu_time_s`` (of the
        LAMMPS process), ``steps``.

    Notes
    -----
    The sphere's centre is at rest by symmetry, so it is not integrated: the platens
    prescribe the approach, and the forces are those of the contact law (plus MDR's
    damping, proportional to the platen speed; ``speed_factor`` checks it).
    """
    r = R * M_PER_MM
    steps = int(round(steps / speed_factor))
    n_unload = int(round((unloading_steps or steps) / speed_factor))
    dt = mdr_time_step(R, E, nu, particle_density)
    d_max = 0.5 * gamma_max * 2.0 * r  # platen displacement, m
    speed = d_max / (steps * dt)
    coeff = mdr_coefficients(E, nu, Y, psi_b, damping)
    every = max(1, steps // 2000)
    box = f"{-2 * r:.10e} {2 * r:.10e}"
    script = f"""# compax MDR peer: one sphere between two rigid platens (SC)
units           si
atom_style      sphere 1
atom_modify     map array
comm_modify     vel yes
newton          off
boundary        f f f
region          box block {box} {box} {box}
create_box      1 box
create_atoms    1 single 0 0 0 units box
set             group all diameter {2 * r:.16e}
set             group all density {particle_density}
pair_style      granular
pair_coeff      * * {coeff}
variable        d equal {speed * dt:.16e}*elapsed
variable        md equal -v_d
region          lo plane 0 0 {-r:.16e} 0 0 1 side in units box move NULL NULL v_d units box
region          hi plane 0 0 {r:.16e} 0 0 -1 side in units box move NULL NULL v_md units box
fix             lo all wall/gran/region granular {coeff} region lo contacts
fix             hi all wall/gran/region granular {coeff} region hi contacts
compute         flo all reduce sum f_lo[4]
compute         fhi all reduce sum f_hi[4]
variable        f equal 0.5*(c_flo-c_fhi)
variable        r equal radius[1]
timestep        {dt:.10e}
thermo          {steps}
fix             out all print {every} "${{d}} ${{f}} ${{r}}" file load.txt screen no
run             {steps}
unfix           out
variable        d equal {d_max:.16e}-{speed * dt:.16e}*elapsed
variable        md equal -v_d
fix             out all print 1 "${{d}} ${{f}} ${{r}}" file unload.txt screen no
fix             stop all halt 1 v_f <= 0.0 error soft
run             {n_unload}
"""
    work = Path(tempfile.mkdtemp(prefix="compax-mdr-sc-"))
    try:
        start = time.perf_counter()
        cpu = _run(script, work)[1]
        wall = time.perf_counter() - start
        tables = [np.loadtxt(work / f, comments="#", ndmin=2) for f in ("load.txt", "unload.txt")]
    finally:
        shutil.rmtree(work, ignore_errors=True)
    frames = []
    for t in tables:
        d, f, rad = t.T
        frames.append(
            pd.DataFrame(
                {
                    "gamma_mm": 2.0 * d / M_PER_MM,
                    "gamma_over_2R": d / r,
                    "force_N": f,
                    "apparent_radius_mm": rad / M_PER_MM,
                }
            )
        )
    # the approach at which the force vanished, between the last two unloading rows
    u = frames[1]
    d_u, f_u = u["gamma_mm"].to_numpy(), u["force_N"].to_numpy()
    k = int(np.argmax(f_u <= 0.0)) if np.any(f_u <= 0.0) else d_u.size - 1
    residual = d_u[k]
    if 0 < k and f_u[k] <= 0.0 < f_u[k - 1]:
        residual = d_u[k] + (d_u[k - 1] - d_u[k]) * (-f_u[k]) / (f_u[k - 1] - f_u[k])
    info = {
        "residual_gamma_mm": float(residual),
        "platen_speed_m_s": speed,
        "time_step_s": dt,
        "wall_time_s": wall,
        "cpu_time_s": cpu,
        "steps": steps,
    }
    return frames[0], frames[1], info


def compax_single_sphere(E: float, nu: float, Y: float, R: float, gamma_over_2R) -> dict:
    r"""compax's SC forces at :math:`\gamma/2R` and the residual approach after unloading.

    Parameters
    ----------
    E, Y : float
        MPa.
    nu : float
    R : float
        Sphere radius, mm.
    gamma_over_2R : (K,) array_like
        Total platen approach over the diameter; the last value is the unloading point.

    Returns
    -------
    dict
        ``semimechanistic_N``, ``similarity_N`` (:class:`contact.PlasticContactLaw` at the
        mirror pair approach :math:`\gamma`, ``loading="SC"``), ``hertz_N``
        (:math:`\tfrac43 \tfrac{E}{1-\nu^2} R^{1/2}\delta^{3/2}`, :math:`\delta = \gamma/2`),
        ``semimechanistic_residual_mm`` and ``similarity_residual_mm`` (residual approach
        :math:`\gamma_p` of the Mesarovic-Johnson branch from the last value).
    """
    from contact import ContactHistory, PlasticContactLaw

    g = 2.0 * R * np.asarray(gamma_over_2R, dtype=float)
    out = {}
    for law in ("semimechanistic", "similarity"):
        contact = PlasticContactLaw(law, E, nu, Y, R, loading="SC")
        response = contact.force(g, ContactHistory.empty(g.size))
        out[f"{law}_N"] = response.force
        last = ContactHistory(g[-1:], response.force[-1:], response.radius[-1:])
        out[f"{law}_residual_mm"] = float(contact.unloading_parameters(last)[0][0])
    out["hertz_N"] = 4.0 / 3.0 * E / (1.0 - nu**2) * np.sqrt(R) * (0.5 * g) ** 1.5
    return out


# --------------------------------------------------------------------------- case 2: die
def run_die_compaction(
    x,
    R,
    die_radius: float,
    height: float,
    E: float,
    nu: float,
    Y: float,
    target_density: float = 0.9,
    *,
    speed_ratio: float = 1.0e-3,
    psi_b: float = 0.5,
    damping: float = 0.5,
    cundall: float = 0.7,
    particle_density: float = 1000.0,
    dt_factor: float = 0.04,
    samples: int = 200,
    hold_fraction: float = 0.05,
    nprocs: int = 1,
) -> tuple[pd.DataFrame, dict]:
    r"""Die compaction of a sphere packing with MDR contacts: load, unload to zero force.

    Parameters
    ----------
    x : (N, 3) float array_like
        Sphere centres, mm (die axis along z, bottom punch at z = 0).
    R : (N,) float array_like
        Radii, mm.
    die_radius, height : float
        Die radius and initial top-punch height, mm.
    E, Y : float
        Young's modulus and yield stress, MPa.
    nu : float
    target_density : float
        Relative density to reach (initial sphere volume over the die volume below the
        punch; MDR keeps the plastic volume); the punch stops one sample window past it, so
        that the last averaged row brackets it.
    speed_ratio : float
        Punch speed over the bar wave speed :math:`\sqrt{E/\rho}`.
    psi_b, damping : float
        MDR bulk-response trigger and normal damping :math:`\eta_{n0}`.
    cundall : float
        Cundall's local non-viscous damping (``fix damping/cundall``), as ``lammps_peer.py``.
    particle_density : float
        kg/m³; at a fixed ``speed_ratio`` the step count does not depend on it.
    dt_factor : float
        Time step factor of :func:`mdr_time_step`; half the documentation's 0.08, with which
        MDR's force became nan for material B.
    samples : int
        Rows of the loading; unloading is sampled with the same window.
    hold_fraction : float
        After the punch force vanishes the punch is held for this fraction of the loading
        steps; the residual die-wall pressure is the mean over that hold.
    nprocs : int
        MPI processes.

    Returns
    -------
    curve : pandas.DataFrame
        Window averages: ``phase`` ("loading", "unloading", "hold"), ``relative_density``,
        ``punch_pressure_MPa``, ``bottom_pressure_MPa``, ``wall_pressure_MPa`` (die force
        over :math:`2\pi R_\mathrm{die} z_\mathrm{punch}`), ``kinetic_energy`` (J),
        ``height_mm``, ``wall_time_s``.
    info : dict
        ``max_density``, ``unloaded_density`` (at the punch height where the punch force,
        averaged over a sample window, first vanished; nan if the punch got back to its
        start first), ``springback`` (the axial recovery :math:`z_0/z_\mathrm{max} - 1`, as
        :func:`contact.packing.die_compaction` defines it),
        ``residual_wall_pressure_MPa`` (mean over the hold), ``knee_density`` and
        ``knee_wall_pressure_MPa`` (where the unloading punch pressure falls to 1 % of its
        largest: a frictionless, non-adhesive compact keeps expanding behind the punch with a
        small force, :func:`unloaded_state`),
        ``wall_time_s``, ``cpu_time_s`` (of the LAMMPS processes), ``time_steps``,
        ``time_step_s``, ``punch_speed_m_s``, ...
    """
    x = np.asarray(x, dtype=float).reshape(-1, 3)
    R = np.asarray(R, dtype=float).ravel()
    volume = float(np.sum(4.0 / 3.0 * np.pi * R**3))
    area = np.pi * die_radius**2
    rho0 = volume / (area * height)
    if target_density <= rho0:
        raise ValueError(
            f"target_density: must exceed the initial relative density {rho0:.4f}, "
            f"got {target_density}"
        )
    h_end = volume / (area * target_density)
    dt = mdr_time_step(R.min(), E, nu, particle_density, dt_factor)
    wave = float(np.sqrt(E * PA_PER_MPA / particle_density))
    travel = (height - h_end) * M_PER_MM
    steps = int(np.ceil(travel / (speed_ratio * wave * dt)))
    speed = travel / (steps * dt)
    every = max(1, steps // (samples * 10))
    repeat = max(1, steps // (samples * every))
    sample = every * repeat
    # one window past the target, so that the window averages bracket the target density
    steps = (int(np.ceil(steps / sample)) + 1) * sample
    travel = speed * steps * dt
    H, Rd = height * M_PER_MM, die_radius * M_PER_MM
    coeff = mdr_coefficients(E, nu, Y, psi_b, damping)
    hold = max(sample, int(hold_fraction * steps))
    script = f"""# compax MDR peer: die compaction by a top punch, then unloading to zero force
units           si
atom_style      sphere 1
atom_modify     map array
comm_modify     vel yes
newton          off
boundary        f f f
read_data       data.spheres
pair_style      granular
pair_coeff      * * {coeff}
neighbor        {0.3 * R.min() * M_PER_MM:.10e} bin
neigh_modify    delay 0 every 1 check yes

variable        dz equal -{speed:.16e}*time
variable        zp equal {H:.16e}+v_dz
region          bottom plane 0 0 0 0 0 1 side in units box
region          die cylinder z 0 0 {Rd:.16e} INF INF side in units box
region          punch plane 0 0 {H:.16e} 0 0 -1 side in units box move NULL NULL v_dz units box
fix             bottom all wall/gran/region granular {coeff} region bottom contacts
fix             die all wall/gran/region granular {coeff} region die contacts
fix             punch all wall/gran/region granular {coeff} region punch contacts
fix             integrate all nve/sphere
fix             damp all damping/cundall {cundall} 0.0

compute         ke all ke
compute         ftop all reduce sum f_punch[4]
compute         fbot all reduce sum f_bottom[4]
variable        fr atom sqrt(f_die[2]^2+f_die[3]^2)
compute         fdie all reduce sum v_fr
variable        ptop equal -c_ftop/{np.pi * Rd**2:.16e}
variable        pbot equal c_fbot/{np.pi * Rd**2:.16e}
variable        pdie equal c_fdie/(2*PI*{Rd:.16e}*v_zp)
variable        wall equal cpu
variable        s equal step
fix             curve all ave/time {every} {repeat} {sample} &
                v_zp v_ptop v_pbot v_pdie c_ke v_wall file curve.txt

timestep        {dt:.10e}
thermo          {max(sample * 10, 1)}
thermo_style    custom step time v_zp v_ptop v_pdie c_ke cpu
thermo_modify   norm no
run             {steps}
print           "MARK loaded ${{s}} ${{zp}}"
variable        dz equal -{travel:.16e}+{speed:.16e}*(time-{steps * dt:.16e})
fix             pavg all ave/time 1 {sample} {sample} v_ptop
variable        pavg equal f_pavg
fix             stop all halt {sample} v_pavg <= 0.0 error soft
run             {steps}
unfix           stop
unfix           pavg
timer           timeout off
print           "MARK unloaded ${{s}} ${{zp}}"
variable        zhold equal ${{zp}}
variable        dz equal v_zhold-{H:.16e}
run             {hold}
print           "MARK held ${{s}}"
"""
    work = Path(tempfile.mkdtemp(prefix="compax-mdr-die-"))
    try:
        x_m, R_m = x * M_PER_MM, R * M_PER_MM
        box = ((-1.05 * Rd, 1.05 * Rd), (-1.05 * Rd, 1.05 * Rd), (-0.05 * H, 1.05 * H))
        write_data(work / "data.spheres", x_m, R_m, box, particle_density, "LAMMPS MDR peer run")
        start = time.perf_counter()
        out, cpu = _run(script, work, nprocs)
        wall = time.perf_counter() - start
        raw = np.loadtxt(work / "curve.txt", comments="#", ndmin=2)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    marks = _marks(out)
    step, z_m, p_top, p_bot, p_die, ke, clock = raw.T
    end_load, end_unload = marks["loaded"][0], marks["unloaded"][0]
    phase = np.where(
        step <= end_load, "loading", np.where(step <= end_unload, "unloading", "hold")
    )
    curve = pd.DataFrame(
        {
            "phase": phase,
            "relative_density": volume / (area * z_m / M_PER_MM),
            "punch_pressure_MPa": p_top / PA_PER_MPA,
            "bottom_pressure_MPa": p_bot / PA_PER_MPA,
            "wall_pressure_MPa": p_die / PA_PER_MPA,
            "kinetic_energy": ke,
            "height_mm": z_m / M_PER_MM,
            "wall_time_s": clock,
        }
    )
    z_max, z_zero = marks["loaded"][1] / M_PER_MM, marks["unloaded"][1] / M_PER_MM
    held = curve[curve["phase"] == "hold"]
    # the unloading run stops at zero force, or with the punch back at its start
    reached = z_zero < height * (1.0 - 1.0e-9)
    info = {
        "particles": int(R.size),
        "initial_density": rho0,
        "max_density": volume / (area * z_max),
        "max_punch_pressure_MPa": float(curve["punch_pressure_MPa"][phase == "loading"].max()),
        "unloaded_density": volume / (area * z_zero) if reached else np.nan,
        "springback": z_zero / z_max - 1.0 if reached else np.nan,
        "residual_wall_pressure_MPa": float(held["wall_pressure_MPa"].mean()),
        "wall_time_s": wall,
        "cpu_time_s": cpu,
        "time_steps": int(step[-1]) if step.size else 0,
        "loading_steps": steps,
        "time_step_s": dt,
        "punch_speed_m_s": speed,
        "speed_ratio": speed / wave,
        "nprocs": int(nprocs),
    }
    info["knee_density"], info["knee_wall_pressure_MPa"] = unloaded_state(curve, 0.01)
    curve.attrs.update(info)
    return curve, info


def at_densities(curve: pd.DataFrame, column: str, densities) -> np.ndarray:
    """``column`` of the loading rows interpolated at ``densities``; nan outside."""
    load = curve[curve["phase"] == "loading"] if "phase" in curve else curve
    rho = np.asarray(load["relative_density"], dtype=float)
    v = np.asarray(load[column], dtype=float)
    order = np.argsort(rho)
    rho, v = rho[order], v[order]
    d = np.asarray(densities, dtype=float)
    if not rho.size:
        return np.full(d.shape, np.nan)
    return np.where((d >= rho[0]) & (d <= rho[-1]), np.interp(d, rho, v), np.nan)


def compax_plastic_die_compaction(packing, E, nu, sigma_y, target_density):
    """compax's elasto-plastic die compaction of ``packing`` (semi-mechanistic DC law).

    :func:`contact.packing.die_compaction` with ``ContactLaw("semimechanistic",
    sigma_y=sigma_y, loading="DC")``, loading to ``target_density`` in 20 steps and unloading
    to zero punch force.  ``E`` and ``nu`` are the spheres' (``packing.spheres``).

    Returns
    -------
    curve : pandas.DataFrame
        A row per step: ``relative_density``, ``punch_pressure_MPa``, ``wall_pressure_MPa``,
        ``phase``.
    attrs : dict
        The dataset's attributes (springback, residual die-wall pressure, Heckel fit).
    """
    import contact.packing as cp

    law = cp.ContactLaw("semimechanistic", sigma_y=sigma_y, loading="DC")
    ds = cp.die_compaction(packing, law, target_density=target_density)
    return ds.to_dataframe().reset_index(), dict(ds.attrs)


def unloaded_state(curve: pd.DataFrame, fraction: float = 0.0) -> tuple[float, float]:
    """Relative density and die-wall pressure (MPa) where the unloading punch force falls.

    Parameters
    ----------
    curve : pandas.DataFrame
        Rows with ``phase``, ``relative_density``, ``punch_pressure_MPa`` and
        ``wall_pressure_MPa``.
    fraction : float
        The state is the first where the punch pressure is at most ``fraction`` times the
        largest of the loading (0: where it vanishes).

    Returns
    -------
    density, wall_pressure : float
        Linearly interpolated between the last unloading row above the threshold and the
        next; nan when the unloading never gets there.
    """
    p_max = float(curve["punch_pressure_MPa"][curve["phase"] == "loading"].max())
    un = curve[curve["phase"] == "unloading"]
    p = un["punch_pressure_MPa"].to_numpy() - fraction * p_max
    rho, w = un["relative_density"].to_numpy(), un["wall_pressure_MPa"].to_numpy()
    below = np.flatnonzero(~(p > 0.0))
    if not below.size:
        return np.nan, np.nan
    k = below[0]
    if k == 0:
        return float(rho[0]), float(w[0])
    t = p[k - 1] / (p[k - 1] - p[k])
    return float(rho[k - 1] + t * (rho[k] - rho[k - 1])), float(w[k - 1] + t * (w[k] - w[k - 1]))


# --------------------------------------------------------------------------- CLI
def _packing(path: Path, n: int, seed: int) -> Path:
    if path.exists():
        return path
    from contact.packing import random_packing

    start = time.perf_counter()
    packing = random_packing(n, seed=seed)
    save_packing(path, packing, float(packing.spheres.E[0]), float(packing.spheres.nu[0]))
    print(
        f"built {n} spheres with contact.packing.random_packing(seed={seed}) in "
        f"{time.perf_counter() - start:.1f} s -> {path}"
    )
    return path


def _sc_case(material: str, speed_check: bool, steps: int) -> str:
    E, nu, Y = MATERIALS[material]
    R = 0.1
    load, unload, info = run_single_sphere(E, nu, Y, R, steps=steps)
    print(
        f"SC single sphere, material {material} (E {E:g} MPa, nu {nu:g}, Y {Y:g} MPa, "
        f"E/Y {E / Y:.1f}), R {R:g} mm: LAMMPS MDR {info['steps']} loading steps of "
        f"{info['time_step_s']:.3g} s, platen speed {info['platen_speed_m_s']:.3g} m/s, "
        f"wall time {info['wall_time_s']:.2f} s (CPU {info['cpu_time_s']:.2f} s)"
    )
    g = np.asarray(SC_REPORT)
    mdr = np.interp(g, load["gamma_over_2R"], load["force_N"])
    cx = compax_single_sphere(E, nu, Y, R, g)
    change = None
    if speed_check:
        slow, _, _ = run_single_sphere(E, nu, Y, R, steps=steps, speed_factor=0.5)
        change = mdr / np.interp(g, slow["gamma_over_2R"], slow["force_N"]) - 1.0
    print("  gamma/2R   MDR (N)   semi-mech SC (N)  ratio   similarity (N)  Hertz (N)")
    for k, gk in enumerate(g):
        print(
            f"  {gk:8.2f} {mdr[k]:9.4g} {cx['semimechanistic_N'][k]:12.4g} "
            f"{cx['semimechanistic_N'][k] / mdr[k]:10.3f} {cx['similarity_N'][k]:12.4g} "
            f"{cx['hertz_N'][k]:12.4g}"
            + (f"   speed x2: {change[k]:+.3%}" if change is not None else "")
        )
    g_max = 2.0 * R * g[-1]
    res = info["residual_gamma_mm"]
    print(
        f"  unloading from gamma/2R {g[-1]:g}: residual approach gamma_p/2R MDR "
        f"{res / (2 * R):.4f}, semi-mechanistic {cx['semimechanistic_residual_mm'] / (2 * R):.4f},"
        f" similarity {cx['similarity_residual_mm'] / (2 * R):.4f}; springback "
        f"(gamma_max - gamma_p)/2R MDR {(g_max - res) / (2 * R):.4f}, semi-mechanistic "
        f"{(g_max - cx['semimechanistic_residual_mm']) / (2 * R):.4f}, similarity "
        f"{(g_max - cx['similarity_residual_mm']) / (2 * R):.4f}; residual platen gap "
        f"{2 * R - res:.5f} mm (MDR); apparent radius at the maximum "
        f"{load['apparent_radius_mm'].iloc[-1]:.5f} mm"
    )
    ratio = cx["semimechanistic_N"] / mdr
    return f"SC {material}: semi-mech/MDR {ratio.min():.2f}-{ratio.max():.2f}"


def _die_case(args, material: str) -> str:
    E, nu, Y = MATERIALS[material]
    path = _packing(args.packing or Path(f"results/bench/packing/packing_{args.n}.npz"), args.n, 0)
    pk = load_packing(path)
    geometry = (pk["x"], pk["R"], pk["die_radius"], pk["height"], E, nu, Y, args.target)
    run_options = {"nprocs": args.nprocs, "dt_factor": args.dt_factor}
    curve, info = run_die_compaction(*geometry, speed_ratio=args.speed, **run_options)
    out = path.with_name(f"{path.stem}_mdr_{material}.csv")
    curve.to_csv(out, index=False)
    print(
        f"die compaction, material {material}: {info['particles']} spheres ({path}), initial "
        f"density {info['initial_density']:.4f}, die radius {pk['die_radius']:.4g} mm; LAMMPS "
        f"MDR {info['time_steps']} steps of {info['time_step_s']:.3g} s, punch "
        f"{info['punch_speed_m_s']:.3g} m/s ({info['speed_ratio']:.1e} of sqrt(E/rho)), "
        f"{info['nprocs']} process(es), wall time {info['wall_time_s']:.1f} s (CPU "
        f"{info['cpu_time_s']:.1f} s); curve -> {out}"
    )
    slow = None
    if args.speed_check:
        slow, slow_info = run_die_compaction(
            *geometry, speed_ratio=0.5 * args.speed, **run_options
        )
        slow.to_csv(path.with_name(f"{path.stem}_mdr_{material}_half_speed.csv"), index=False)
        print(
            f"  half speed run: wall time {slow_info['wall_time_s']:.1f} s (CPU "
            f"{slow_info['cpu_time_s']:.1f} s)"
        )
    compax_curve = None
    if args.compax:
        from contact.packing import Packing, Spheres

        packing = Packing(Spheres(pk["x"], pk["R"], E, nu), pk["die_radius"], pk["height"])
        start = time.perf_counter()
        compax_curve, compax_attrs = compax_plastic_die_compaction(packing, E, nu, Y, args.target)
        compax_time = time.perf_counter() - start
        print(
            f"  compax semi-mechanistic (DC) die compaction: {compax_time:.1f} s wall; "
            f"MDR / compax wall time {info['wall_time_s'] / compax_time:.2f}"
        )
    rho = np.asarray(DIE_REPORT)
    p = at_densities(curve, "punch_pressure_MPa", rho)
    w = at_densities(curve, "wall_pressure_MPa", rho)
    ps = at_densities(slow, "punch_pressure_MPa", rho) if slow is not None else None
    pc = (
        at_densities(compax_curve, "punch_pressure_MPa", rho) if compax_curve is not None else None
    )
    print(
        "  density  punch MDR (MPa)  die wall MDR (MPa)"
        + ("  speed x2" if ps is not None else "")
        + ("  compax punch (MPa)" if pc is not None else "")
    )
    for k, r in enumerate(rho):
        line = f"  {r:7.2f} {p[k]:14.4g} {w[k]:17.4g}"
        if ps is not None:
            line += f"  {p[k] / ps[k] - 1.0:+8.2%}"
        if pc is not None:
            line += f"  {pc[k]:14.4g}"
        print(line)
    print(
        f"  max density {info['max_density']:.4f} (punch {info['max_punch_pressure_MPa']:.4g} "
        f"MPa), after unloading {info['unloaded_density']:.4f}"
        + (" (punch back at its start first)" if np.isnan(info["unloaded_density"]) else "")
        + f": springback "
        f"{info['springback']:.4f}; residual die-wall pressure "
        f"{info['residual_wall_pressure_MPa']:.4g} MPa; punch pressure down to 1 % of its "
        f"maximum at density {info['knee_density']:.4f} (springback "
        f"{info['max_density'] / info['knee_density'] - 1.0:.4f}), die wall "
        f"{info['knee_wall_pressure_MPa']:.4g} MPa there"
    )
    if compax_curve is not None:
        rho_max = float(compax_curve["relative_density"][compax_curve["phase"] == "loading"].max())
        rho_zero, _ = unloaded_state(compax_curve)
        rho_knee, w_knee = unloaded_state(compax_curve, 0.01)
        print(
            f"  compax: max density {rho_max:.4f}, after unloading {rho_zero:.4f}: springback "
            f"{rho_max / rho_zero - 1.0:.4f} (where the punch leaves: unloaded density "
            f"{compax_attrs.get('unloaded_density', np.nan):.4f}); residual die-wall pressure "
            f"{compax_attrs.get('residual_wall_pressure_MPa', np.nan):.4g} MPa; 1 % of the "
            f"maximum punch pressure at density {rho_knee:.4f}, die wall {w_knee:.4g} MPa; "
            f"Heckel P_y {compax_attrs.get('heckel_yield_pressure_MPa', np.nan):.4g} MPa"
        )
    if slow is not None:
        print(
            f"  half speed: springback {slow_info['springback']:.4f}, residual die-wall "
            f"pressure {slow_info['residual_wall_pressure_MPa']:.4g} MPa, 1 % of the maximum "
            f"at density {slow_info['knee_density']:.4f}, die wall "
            f"{slow_info['knee_wall_pressure_MPa']:.4g} MPa"
        )
    p_target = at_densities(curve, "punch_pressure_MPa", [args.target])[0]
    return (
        f"die {material} n={info['particles']}: p({args.target:.2f}) {p_target:.4g} MPa, "
        "springback "
        f"{info['springback']:.4f}, residual wall {info['residual_wall_pressure_MPa']:.3g} MPa, "
        f"{info['wall_time_s']:.0f} s"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=("sc", "die", "both"), default="both")
    parser.add_argument("--material", choices=sorted(MATERIALS), nargs="+", default=["A"])
    parser.add_argument("--sc-steps", type=int, default=400000, help="SC loading steps")
    parser.add_argument("--packing", type=Path, default=None, help="packing npz (die case)")
    parser.add_argument("--n", type=int, default=500, help="spheres if --packing is missing")
    parser.add_argument("--target", type=float, default=0.9)
    parser.add_argument("--speed", type=float, default=1.0e-3, help="punch speed / wave speed")
    parser.add_argument("--nprocs", type=int, default=1)
    parser.add_argument(
        "--dt-factor", type=float, default=0.04, help="die time step over sqrt(m/(kappa R))"
    )
    parser.add_argument("--speed-check", action="store_true", help="rerun at half the speed")
    parser.add_argument("--compax", action="store_true", help="add compax's plastic curve")
    args = parser.parse_args(argv)

    summary = []
    for material in args.material:
        if args.case in ("sc", "both"):
            summary.append(_sc_case(material, args.speed_check, args.sc_steps))
        if args.case in ("die", "both"):
            summary.append(_die_case(args, material))
    print("summary: " + "; ".join(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
