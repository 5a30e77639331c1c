"""Sub-commands of the micro-CT stage: ``ct-phantom``, ``ct-segment``, ``ct-tessellate``,
``ct-compare``.

Each writes its outputs atomically with a provenance record (package version, input
SHA-256s, the settings that produced it) and raises :class:`pipeline.InputError` on bad
input.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pipeline._errors import InputError
from pipeline.ct._thresholds import check_fractions
from pipeline.io._files import read_json, reading


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the micro-CT sub-commands to the ``compax`` parser."""
    _register_phantom(subparsers)
    _register_segment(subparsers)
    _register_tessellate(subparsers)
    _register_compare(subparsers)


# ---------------------------------------------------------------- ct-phantom
def _register_phantom(subparsers) -> None:
    p = subparsers.add_parser(
        "ct-phantom",
        help="write a synthetic micro-CT scan with ground truth",
        description="Write a phantom cylinder (sucrose grains, aluminium spheres, pores, "
        "binder) as NRecon-style 8-bit slices plus its true labels; deterministic by seed.",
    )
    p.add_argument("--out-dir", required=True, help="folder for the slices and the truth")
    p.add_argument("--name", default="phantom", help="file name prefix")
    p.add_argument("--shape", type=int, nargs=3, default=(48, 128, 128), metavar=("Z", "Y", "X"))
    p.add_argument("--voxel-size-um", type=float, default=10.0)
    p.add_argument("--diameter-mm", type=float, default=1.1)
    p.add_argument(
        "--fractions",
        type=float,
        nargs=4,
        metavar=("PORE", "BINDER", "SUC", "AL"),
        help="target volume fractions (default: from --formulation)",
    )
    p.add_argument("--formulations", help="formulations.yaml (with --formulation)")
    p.add_argument("--formulation", help="formulation name, e.g. 85-15")
    p.add_argument("--porosity", type=float, default=0.09, help="porosity with --formulation")
    p.add_argument("--sucrose-size-um", type=float, nargs=2, default=(106.0, 355.0))
    p.add_argument(
        "--core-enrichment",
        type=float,
        default=0.0,
        help="sucrose fraction excess at the axis (absolute)",
    )
    p.add_argument("--noise-sigma", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=0, help="structure seed")
    p.add_argument("--noise-seed", type=int, default=0, help="scan noise seed")
    p.set_defaults(func=ct_phantom)


def _formulation_entry(path, name) -> tuple[dict, dict]:
    from pipeline.config import read_yaml
    from pipeline.formulation import mass_fractions

    data = read_yaml(path)
    entry = data.get("formulations", {}).get(name)
    if entry is None:
        raise InputError(f"formulation {name!r}: expected a key of 'formulations'", path)
    try:
        w = mass_fractions(entry["solids_loading"], entry["additive_content"])
    except (KeyError, ValueError) as error:
        raise InputError(f"formulation {name!r}: {error}", path) from None
    densities = data.get("densities_g_cm3")
    if not isinstance(densities, dict):
        raise InputError("densities_g_cm3: expected phase -> density (g/cm3)", path)
    return w, densities


def ct_phantom(args: argparse.Namespace) -> int:
    from pipeline.io import write_json_atomic
    from pipeline.synthetic.phantom import PhantomSpec, write_phantom

    if args.fractions is not None:
        fractions = dict(
            zip(("pore", "binder", "sucrose", "aluminium"), args.fractions, strict=True)
        )
    elif args.formulations and args.formulation:
        w, rho = _formulation_entry(args.formulations, args.formulation)
        volumes = {k: w[k] / rho[k] for k in w if w[k] > 0}
        total = sum(volumes.values())
        fractions = {"pore": args.porosity}
        fractions.update(
            {
                k: (1 - args.porosity) * volumes.get(k, 0.0) / total
                for k in ("binder", "sucrose", "aluminium")
            }
        )
    else:
        raise InputError("ct-phantom: expected --fractions or --formulations with --formulation")
    source = "--fractions" if args.fractions is not None else "--porosity and --formulation"
    check_fractions(fractions, field=f"ct-phantom {source}")
    spec = PhantomSpec(
        shape=tuple(args.shape),
        voxel_size_um=args.voxel_size_um,
        diameter_mm=args.diameter_mm,
        fractions=fractions,
        sucrose_size_um=tuple(args.sucrose_size_um),
        core_enrichment=args.core_enrichment,
        noise_sigma=args.noise_sigma,
        seed=args.seed,
    )
    out = Path(args.out_dir)
    paths = write_phantom(out, spec, name=args.name, noise_seed=args.noise_seed)
    truth = json.loads(paths["truth"].read_text(encoding="utf-8"))
    if args.formulations and args.formulation:
        # The weight a balance would show: true phase volumes times the densities.
        w, rho = _formulation_entry(args.formulations, args.formulation)
        labels_volume_cm3 = _true_volume_cm3(paths["labels"], args.voxel_size_um)
        truth["weight_g"] = labels_volume_cm3 * sum(
            truth["fractions"][k] * rho[k] for k in ("binder", "sucrose", "aluminium") if k in rho
        )
        truth["height_mm"] = args.shape[0] * args.voxel_size_um * 1e-3
        write_json_atomic(paths["truth"], truth)
    print(f"phantom {args.name}: {args.shape} voxels -> {out}")
    return 0


def _true_volume_cm3(labels_path, voxel_size_um) -> float:
    import tifffile

    labels = tifffile.imread(labels_path)
    return float(np.count_nonzero(labels)) * (voxel_size_um * 1e-4) ** 3


# ---------------------------------------------------------------- ct-segment
def _register_segment(subparsers) -> None:
    p = subparsers.add_parser(
        "ct-segment",
        help="one scan: ingest, mask, thresholds, segmentation and pictures",
        description="Read a reconstructed stack slab by slab, shrink-wrap the specimen, "
        "preprocess (rings, cupping, 3D Gaussian), find thresholds that match the mass-"
        "balance volume fractions, write the label stack and the report pictures.",
    )
    p.add_argument("stack", help="NRecon slice folder, multi-page TIFF or OME-TIFF")
    p.add_argument("--voxel-size-um", type=float, help="override the metadata voxel size")
    p.add_argument("--drop-top", type=int, default=68, help="edge slices dropped at the start")
    p.add_argument("--drop-bottom", type=int, default=70, help="edge slices dropped at the end")
    p.add_argument("--targets-json", help="JSON with target volume fractions ('fractions')")
    p.add_argument("--formulations", help="formulations.yaml (mass balance targets)")
    p.add_argument("--formulation", help="formulation name of the specimen")
    p.add_argument("--weight-g", type=float, help="specimen weight (mass balance)")
    p.add_argument("--height-mm", type=float, help="measured specimen height (mass balance)")
    p.add_argument("--method", default="unsmoothed-al", choices=("unsmoothed-al", "smoothed"))
    p.add_argument("--smoothing-sigma-vox", type=float, default=1.0)
    p.add_argument("--no-ring-removal", action="store_true")
    p.add_argument("--no-cupping-correction", action="store_true")
    p.add_argument(
        "--cupping-coefficient",
        type=float,
        help="use this cupping coefficient (e.g. the first scan's) instead of fitting",
    )
    p.add_argument(
        "--cupping-from",
        metavar="SUMMARY_JSON",
        help="use the cupping coefficient of another scan's ct-segment summary (the first "
        "scan of the specimen), so all scans of a specimen get the same correction",
    )
    p.add_argument(
        "--labels",
        required=True,
        help="output label volume: a .zarr folder (fast, chunked) or a .tif (tiled BigTIFF)",
    )
    p.add_argument(
        "--scheduler",
        help="run the chunked passes on this dask.distributed scheduler (address, e.g. "
        "tcp://host:8786, or 'local' for a LocalCluster on this machine)",
    )
    p.add_argument("--thresholds", required=True, help="output Table 4.7-like CSV")
    p.add_argument("--summary", required=True, help="output JSON summary")
    p.add_argument("--histogram-png", required=True)
    p.add_argument("--axial-png", required=True, help="central cross-section along the height")
    p.add_argument("--transverse-png", required=True, help="transverse slices per disc")
    p.set_defaults(func=ct_segment)


def _target_file(path: Path) -> dict:
    """The checked fractions of a ``--targets-json`` file (``fractions`` or the top level)."""
    data = read_json(path, "target fractions")
    fractions = data.get("fractions", data) if isinstance(data, dict) else None
    if not isinstance(fractions, dict):
        raise InputError("expected a mapping 'fractions': phase -> volume fraction", path)
    check_fractions(fractions, path)
    return fractions


def _targets(args, given: dict | None, v_voi_mm3: float, h_voi_mm: float) -> tuple[dict, dict]:
    """Target volume fractions and the record of how they were obtained."""
    if given is not None:
        return given, {"source": "targets_json"}
    if not (args.formulations and args.formulation and args.weight_g and args.height_mm):
        raise InputError(
            "ct-segment: expected --targets-json, or --formulations, --formulation, "
            "--weight-g and --height-mm for the mass balance"
        )
    from pipeline.formulation import specimen_volume, volume_fractions

    w, rho = _formulation_entry(args.formulations, args.formulation)
    try:
        volume_cm3 = specimen_volume(v_voi_mm3, args.height_mm, h_voi_mm)
        fractions = volume_fractions(args.weight_g, volume_cm3, w, rho)
    except ValueError as error:
        raise InputError(f"mass balance: {error}") from None
    record = {
        "source": "mass_balance",
        "volume_cm3": volume_cm3,
        "weight_g": args.weight_g,
        "height_mm": args.height_mm,
        "formulation": args.formulation,
    }
    return fractions, record


def _reference_cupping(path) -> float:
    """Cupping coefficient recorded in a ct-segment summary."""

    summary = read_json(path, "a ct-segment summary")
    with reading(path, "a ct-segment summary with survey.cupping_coefficient"):
        return float(summary["survey"]["cupping_coefficient"])


def _dask_client(address: str | None):
    """A dask.distributed client for ``--scheduler`` (None: run the chunks in process)."""
    if not address:
        return None
    from distributed import Client, LocalCluster

    if address == "local":
        return Client(LocalCluster(n_workers=2, threads_per_worker=1, processes=True))
    return Client(address)


def ct_segment(args: argparse.Namespace) -> int:
    from pipeline.ct._pictures import save_histogram_png, save_slices_png
    from pipeline.ct._preprocess import PreprocessSettings
    from pipeline.ct._segment import (
        PRIMARY_LEVELS_PER_GRAY,
        scan_histogram,
        scan_thresholds,
        segment_scan,
        survey_scan,
    )
    from pipeline.io import atomic_path, provenance, write_csv_atomic, write_json_atomic
    from pipeline.io._provenance import atomic_directory, provenance_json
    from pipeline.io.ct_labels import is_zarr
    from pipeline.io.ct_stack import open_stack

    # A bad targets file is refused before the scan is read.
    given = _target_file(Path(args.targets_json)) if args.targets_json else None
    stack = open_stack(
        args.stack,
        voxel_size_um=args.voxel_size_um,
        drop_top=args.drop_top,
        drop_bottom=args.drop_bottom,
    )
    settings = PreprocessSettings(
        ring_removal=not args.no_ring_removal,
        cupping_correction=not args.no_cupping_correction,
        smoothing_sigma_vox=args.smoothing_sigma_vox,
    )
    cupping = args.cupping_coefficient
    if args.cupping_from:
        cupping = _reference_cupping(args.cupping_from)
    survey = survey_scan(stack, settings, cupping_coefficient=cupping)
    targets, target_record = _targets(args, given, survey.v_voi_mm3, survey.h_voi_mm)
    client = _dask_client(args.scheduler)
    hist = scan_histogram(stack, survey, settings, client=client)
    thresholds = scan_thresholds(hist, targets, method=args.method)

    config = {
        "stack": stack.record(),
        "preprocess": settings.as_dict(),
        "method": args.method,
        "targets": target_record,
        "drop_top": args.drop_top,
        "drop_bottom": args.drop_bottom,
    }
    inputs = [p for p in _stack_files(stack)]
    if args.targets_json:
        inputs.append(Path(args.targets_json))
    if args.formulations:
        inputs.append(Path(args.formulations))
    record = provenance(inputs, config)
    atomic = atomic_directory if is_zarr(args.labels) else atomic_path
    with atomic(args.labels) as tmp:
        seg = segment_scan(
            stack,
            survey,
            settings,
            thresholds,
            labels_path=tmp,
            description="compax labels; provenance: " + provenance_json(record),
            client=client,
        )

    table = thresholds.table()
    table["achieved_fraction"] = [seg.achieved[p] for p in table["phase"]]
    write_csv_atomic(args.thresholds, table, record)
    summary = {
        "provenance": record,
        "survey": survey.record(),
        "v_voi_mm3": survey.v_voi_mm3,
        "targets": thresholds.targets,
        "achieved": seg.achieved,
        "max_abs_fraction_error": max(
            abs(seg.achieved[p] - thresholds.targets[p]) for p in seg.achieved
        ),
        "thresholds": thresholds.record(),
        "voxel_size_um": stack.voxel_size_um,
        "shape": list(stack.shape),
    }
    write_json_atomic(args.summary, summary)
    bounds = [t / PRIMARY_LEVELS_PER_GRAY for t in thresholds.main.thresholds]
    title = Path(args.stack).name
    if thresholds.aluminium is not None:
        al = thresholds.aluminium.ranges_8bit["aluminium"]
        title += f" (aluminium: unsmoothed gray {al[0]}-{al[1]})"
    save_histogram_png(args.histogram_png, hist, bounds, title=title)
    vs = stack.voxel_size_mm
    save_slices_png(
        args.axial_png,
        [seg.axial_labels],
        ["central section along the height"],
        vs,
        suptitle=Path(args.stack).name,
    )
    zs = list(seg.transverse)
    save_slices_png(
        args.transverse_png,
        [seg.transverse[z][0] for z in zs],
        [f"slice {z}" for z in zs],
        vs,
        suptitle=Path(args.stack).name,
    )
    print(f"{args.stack}: max |achieved - target| = {summary['max_abs_fraction_error']:.2e}")
    return 0


def _stack_files(stack) -> list[Path]:
    if stack._files:
        return list(stack._files)
    return [stack._series_file]


# ---------------------------------------------------------------- ct-tessellate
def _register_tessellate(subparsers) -> None:
    p = subparsers.add_parser(
        "ct-tessellate",
        help="disc x sector x ring volume fractions of a label stack (Ch. 4.6)",
    )
    p.add_argument("labels", help="label stack from ct-segment")
    p.add_argument("--summary", help="ct-segment summary JSON (voxel size and fitted axis)")
    p.add_argument("--voxel-size-um", type=float, help="voxel size (default: from --summary)")
    p.add_argument("--n-discs", type=int, default=3)
    p.add_argument("--n-sectors", type=int, default=20)
    p.add_argument("--ring-width-mm", type=float, default=0.6)
    p.add_argument("--r-max-mm", type=float, default=12.0)
    p.add_argument("--out", required=True, help="output netCDF")
    p.add_argument("--profiles-csv", required=True, help="output radial profiles CSV")
    p.set_defaults(func=ct_tessellate)


def ct_tessellate(args: argparse.Namespace) -> int:
    from pipeline.ct._compare import radial_profiles
    from pipeline.ct._tessellation import SpecimenAxis, radial_tessellation
    from pipeline.io import provenance, write_csv_atomic, write_netcdf_atomic
    from pipeline.io.ct_stack import open_stack

    axis = None
    voxel = args.voxel_size_um
    inputs = [Path(args.labels)]
    if args.summary:
        path = Path(args.summary)
        summary = read_json(path, "a ct-segment summary")
        with reading(path, "a ct-segment summary with survey.axis and voxel_size_um"):
            fitted = summary["survey"]["axis"]
            axis = SpecimenAxis(tuple(fitted["center_yx"]), tuple(fitted["slope_yx"]))
            voxel = voxel or summary["voxel_size_um"]
        inputs.append(path)
    labels = open_stack(args.labels, voxel_size_um=voxel)
    geometry = {
        "n_discs": args.n_discs,
        "n_sectors": args.n_sectors,
        "ring_width_mm": args.ring_width_mm,
        "r_max_mm": args.r_max_mm,
    }
    try:
        ds = radial_tessellation(labels, labels.voxel_size_mm, axis=axis, **geometry)
    except InputError as error:
        if error.path is not None:
            raise
        raise InputError(error.problem, args.labels) from None
    record = provenance(inputs, {"geometry": geometry, "voxel_size_um": labels.voxel_size_um})
    write_netcdf_atomic(args.out, ds, record)
    write_csv_atomic(args.profiles_csv, radial_profiles([ds], [Path(args.labels).stem]), record)
    print(f"{args.labels}: tessellation {dict(ds.sizes)} -> {args.out}")
    return 0


# ---------------------------------------------------------------- ct-compare
def _register_compare(subparsers) -> None:
    p = subparsers.add_parser(
        "ct-compare",
        help="radial profiles of the scans of a specimen and significant changes",
    )
    p.add_argument("tessellations", nargs="+", help="netCDF files in scan order")
    p.add_argument("--names", nargs="+", help="scan names (default: file stems)")
    p.add_argument("--n-boot", type=int, default=2000)
    p.add_argument("--alpha", type=float, default=0.05, help="false discovery rate")
    p.add_argument("--profiles-csv", required=True)
    p.add_argument("--differences-csv", required=True)
    p.add_argument("--figure-dir", required=True, help="one PNG per phase")
    p.set_defaults(func=ct_compare)


def ct_compare(args: argparse.Namespace) -> int:
    import pandas as pd
    import xarray as xr

    from pipeline.ct._compare import compare_scans, radial_profiles, save_profiles_png
    from pipeline.io import provenance, write_csv_atomic

    names = args.names or [Path(p).stem for p in args.tessellations]
    if len(names) != len(args.tessellations):
        raise InputError("ct-compare: expected one --names entry per tessellation")
    datasets = []
    for path in args.tessellations:
        try:
            with xr.open_dataset(path, engine="netcdf4") as ds:
                datasets.append(ds.load())
        except (OSError, ValueError) as error:
            raise InputError(f"cannot read tessellation: {error}", path) from None
    profiles = radial_profiles(datasets, names)
    frames = []
    for k in range(1, len(datasets)):
        diff = compare_scans(datasets[k - 1], datasets[k], n_boot=args.n_boot, alpha=args.alpha)
        diff.insert(0, "after", names[k])
        diff.insert(0, "before", names[k - 1])
        frames.append(diff)
    differences = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    record = provenance(
        args.tessellations, {"n_boot": args.n_boot, "alpha": args.alpha, "names": names}
    )
    write_csv_atomic(args.profiles_csv, profiles, record)
    write_csv_atomic(args.differences_csv, differences, record)
    figure_dir = Path(args.figure_dir)
    figure_dir.mkdir(parents=True, exist_ok=True)
    for phase in datasets[0]["phase"].values:
        last = differences[differences["after"] == names[-1]] if frames else None
        save_profiles_png(
            figure_dir / f"{phase}.png",
            profiles,
            str(phase),
            differences=last,
            title=f"volume distribution of {phase}",
        )
    n_sig = int(differences["significant"].sum()) if frames else 0
    print(f"compared {len(datasets)} scans: {n_sig} significant changes")
    return 0
