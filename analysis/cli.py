"""The ``pennate`` command line.

It lives in ``analysis``, the top of the dependency chain (``fullfe`` <- ``rom`` <- ``analysis``),
so that every package's commands can be wired here without ``fullfe`` importing the others.
"""

from __future__ import annotations

import argparse
import logging
import sys

from fullfe.base import layout


def _version(args) -> int:
    import jax
    import skfem

    from fullfe import __version__

    print(f"pennate {__version__} (jax {jax.__version__}, scikit-fem {skfem.__version__})")
    return 0


def _bench(args) -> int:
    if args.what == "engine":
        from fullfe.bench.kernels import bench_engine

        return bench_engine(elements=args.elements, repeats=args.repeats)
    if args.what == "fe":
        from fullfe.bench.sweep import bench_fe

        return bench_fe(jobs=args.jobs, profiles=args.profiles, steps=args.steps)
    if args.what == "rom":
        from pathlib import Path

        from fullfe.muscle.model import build_model
        from rom.bench.speed import bench_rom

        bench_rom(build_model(_config(args)), Path(args.out), batch=args.batch,
                  validate=args.validate)
        return 0
    raise SystemExit(f"unknown benchmark '{args.what}'")


def _fe(args) -> int:
    from pathlib import Path

    import numpy as np

    from fullfe.muscle.lengths import get_length
    from fullfe.muscle.profiles import parse_profiles, resolution_warning
    from fullfe.runs.sweep import run_sweep

    cfg = _config(args)
    profiles = parse_profiles(args.profiles, duration=float(cfg["time"]["duration"]))
    length = get_length(args.length, duration=float(cfg["time"]["duration"]))
    times = np.linspace(0.0, float(cfg["time"]["duration"]), int(cfg["time"]["steps"]) + 1)
    for p in profiles:
        if (w := resolution_warning(p, times)) is not None:
            logging.getLogger("pennate").warning(f"warning: {w}")
    failures = run_sweep(profiles, cfg, Path(args.out), jobs=args.jobs, scheduler=args.scheduler,
                         outputs=_outputs(args.outputs), length=length)
    if failures:
        print(f"pennate fe: {len(failures)} profile(s) failed: "
              f"{', '.join(f['profile']['name'] for f in failures)}", file=sys.stderr)
        return 1
    return 0


def _outputs(text: str | None):
    """``--outputs``: None (all), ``none`` or a comma-separated list."""
    if text is None or text == "all":
        return None
    return () if text == "none" else tuple(t.strip() for t in text.split(",") if t.strip())


def _study(args) -> int:
    from analysis.report.study import summary_lines
    from analysis.studies.run import run_study

    study = run_study(args.out, _config(args), vary=args.vary, design_spec=args.design,
                      jobs=args.jobs, scheduler=args.scheduler, profiles=args.profiles,
                      outputs=_outputs(args.outputs), seed=args.seed,
                      figure=not args.no_figures)
    from analysis.figures.study import verdict_table
    from fullfe.base.io import read_csv

    table = verdict_table(*read_csv(study.files[0]))
    print(f"study: {len(study.variants)} variant(s) in {study.wall_s:.0f} s; "
          f"{', '.join(str(f) for f in study.files)}")
    print("\n".join(summary_lines(table)))
    if study.failures:
        print(f"pennate study: {len(study.failures)} profile run(s) failed: " + ", ".join(
            f"{f['profile']['name']} [{f['variant']}]" for f in study.failures), file=sys.stderr)
        return 1
    return 0


def _study_infer(args) -> int:
    from pathlib import Path

    from analysis.report.infer import summary_lines
    from analysis.studies.infer import run_infer_study
    from fullfe.runs.sweep import default_jobs

    rom_file = Path(args.rom) if args.rom else layout.rom_file(args.out)
    if not rom_file.is_file():
        raise ValueError(f"no reduced model at '{rom_file}': run `pennate reproduce --out "
                         f"{args.out}` first, or pass --rom FILE")
    profiles = [p.strip() for p in args.profiles.split(",")] if args.profiles else None
    folder = run_infer_study(Path(args.out), rom_file, args.jobs or default_jobs(), profiles)
    print("\n".join(summary_lines(folder)))
    print(f"wrote {folder}/cases.csv, summary.csv, infer_study.png")
    return 0


def _study_nonisometric(args) -> int:
    from analysis.report.nonisometric import summary_lines
    from analysis.studies.nonisometric import run_nonisometric

    study = run_nonisometric(args.out, _config(args), jobs=args.jobs, scheduler=args.scheduler,
                             figure=not args.no_figures, outputs=_outputs(args.outputs) or ())
    print(f"study nonisometric: {study.wall_s:.0f} s; {study.folder}/claims.csv, "
          f"correlations.csv" + ("" if args.no_figures else ", fig_nonisometric.png"))
    print("\n".join(summary_lines(study.folder)))
    if study.failures:
        print(f"pennate study: {len(study.failures)} run(s) failed: " + ", ".join(
            f"{f['profile']['name']} [{f['contraction']}]" for f in study.failures),
            file=sys.stderr)
        return 1
    return 0


def _config(args):
    from fullfe.base.config import load_config

    overrides = {} if getattr(args, "steps", None) is None else {"time": {"steps": args.steps}}
    cfg = load_config(args.config, **overrides)
    if cfg["time"]["steps"] < 1:
        raise ValueError(f"--steps must be >= 1, got {cfg['time']['steps']}")
    return cfg


def _reproduce(args) -> int:
    from analysis.reproduce import reproduce

    return reproduce(args.out, _config(args), profiles=args.profiles, jobs=args.jobs,
                     figures=not args.no_figures, rom=not args.no_rom, cv=not args.no_cv)


def _report(args) -> int:
    from analysis.reproduce import report

    print(f"report: {report(args.out, _config(args), figures=not args.no_figures)}")
    return 0


def _rom_train(args) -> int:
    from fullfe.muscle.model import build_model
    from rom.reduction.settings import RomSettings
    from rom.training.pipeline import train

    cfg = _config(args)
    settings = RomSettings.from_config(cfg)
    if args.train:
        settings = settings.replace(training=tuple(args.train.split(",")))
    if args.modes is not None:
        settings = settings.replace(modes=args.modes)
    if args.tol is not None:  # as many modes as the tolerance keeps
        settings = settings.replace(modes=None, pod_rtol=args.tol)
    if args.lengths:
        from rom.training.lengths import summary_lines, train_lengths, validate_lengths

        fom = build_model(cfg)
        path = train_lengths(fom, args.from_, settings, jobs=args.jobs)
        print("\n".join(summary_lines(path, validate_lengths(fom, args.from_, jobs=args.jobs))))
        return 0
    train(build_model(cfg), args.from_, settings)
    return 0


def _query(args) -> int:
    from pathlib import Path

    from fullfe.muscle.lengths import get_length
    from fullfe.muscle.model import build_model
    from rom.query import ISOMETRIC_ONLY, query, query_length

    spec = args.csv or args.profile
    if not spec:
        raise ValueError("give --profile SPEC or --csv FILE")
    cfg = _config(args)
    if not get_length(args.length, float(cfg["time"]["duration"])).isometric:  # bad: status 2
        from rom.training.lengths import lengths_file

        model = Path(args.rom) if args.rom else lengths_file(args.out)
        if args.no_fallback and not model.is_file():
            print(f"pennate query: no reduced answer, UNTRUSTED: {ISOMETRIC_ONLY} (drop "
                  f"--no-fallback to have it answer)", file=sys.stderr)
            return 1
        res = query_length(build_model(cfg), spec, args.length, Path(args.out),
                           plot=args.plot, rom_file=model, fallback=not args.no_fallback)
        print("\n".join(res.lines()))
        return 0 if res.trusted else 1
    rom_file = Path(args.rom) if args.rom else layout.rom_file(args.out)
    if not rom_file.is_file():
        raise ValueError(f"no reduced model at '{rom_file}': run `pennate rom train --from "
                         f"{args.out}` first, or pass --rom FILE")
    res = query(build_model(cfg), spec, rom_file, Path(args.out), plot=args.plot,
                verify=args.verify, fallback=not args.no_fallback)
    print("\n".join(res.lines()))
    return 0 if res.trusted else 1


def _query_resident(args) -> int | None:
    """``pennate query`` answered by a resident process (``pennate serve``) when one serves
    its model; ``None`` when none does (or ``--local``). Imports nothing heavy."""
    moving = args.length is not None and args.length.strip().lower() != "isometric"
    if args.local or moving:  # a length history: the FE, in this process
        return None
    from analysis.serve import query_via_resident

    answer = query_via_resident(args)
    if answer is None:
        return None
    for line in answer["stderr"]:
        print(line, file=sys.stderr)
    print(f"(answered by `pennate serve`, process {answer['pid']})", file=sys.stderr)
    print("\n".join(answer["stdout"]))
    return int(answer["status"])


def _serve(args) -> int:
    from pathlib import Path

    from analysis.serve import rom_file_of, serve

    return serve(rom_file_of(args), None if args.config is None else Path(args.config),
                 idle=args.idle)


def _infer(args) -> int:
    from pathlib import Path

    import numpy as np

    from rom.inference.files import run_infer
    from rom.inference.force import InferSettings
    from rom.inference.measurements import parse_noise
    from rom.reduction.io import load_rom

    rom_file = Path(args.rom) if args.rom else layout.rom_file(args.out)
    noise = parse_noise(args.noise)  # bad input fails here, before the model loads
    columns = tuple(c.strip() for c in args.columns.split(",")) if args.columns else None
    given = {"coefficients": args.coefficients, "smoothing": args.smoothing}
    settings = InferSettings(**{k: v for k, v in given.items() if v is not None})
    if args.baseline < 0:
        raise ValueError(f"--baseline must be >= 0 training runs, got {args.baseline}")
    res, folder, base = run_infer(load_rom(rom_file), Path(args.data), Path(args.out), noise,
                                  columns, settings, args.baseline)
    peak = int(np.argmax(res.force))
    print(f"{res.data.name}: peak force {res.force[peak]:.4g} N (95 % band "
          f"{res.force_lo[peak]:.4g} to {res.force_hi[peak]:.4g}) at t = {res.times[peak]:g} s; "
          f"noise {res.sigma_source}: " + ", ".join(
              f"{c} {s:.3g}" for c, s in zip(res.data.columns, res.sigma, strict=True)))
    if base is not None:
        print(f"  ridge baseline: peak force {np.max(base):.4g} N")
    est = res.solution.estimate
    if est is not None and est.upper:
        print("  reduced model's estimated error at the fitted history (upper bound): "
              + ", ".join(f"{g} {est.estimated[g]:.2%} ({est.upper[g]:.2%})" for g in est.upper))
    if res.consistent is False:
        print(f"  MISFIT: the residuals are {np.sqrt(res.chi2_per_dof):.2g} times the given noise: "
              f"the activation's {res.theta.size + 1} coefficients (or the model) do not "
              f"represent these data, and the band is too narrow; try more --coefficients")
    if not res.trusted:
        why = "; ".join(est.reasons) if est is not None and est.reasons else "no error estimate"
        print(f"  UNTRUSTED: the reduced model's answer at the fitted history is not trusted "
              f"({why})")
    print(f"wrote {folder}/estimate.csv, residuals.csv, fit.png, meta.json")
    return 0 if res.trusted and res.consistent is not False else 1


def _explore(args) -> int:
    try:
        from analysis.explore.app import explore
    except ModuleNotFoundError as err:
        if err.name not in ("dash", "plotly", "flask", "werkzeug"):
            raise
        raise ValueError(f"pennate explore needs Dash ({err.name} is not installed): "
                         f"pip install -e '.[explore]'") from None
    return explore(args.rom, port=args.port)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pennate", description=(
        "Force, intramuscular pressure and strains of a pennate muscle: full FE model, "
        "reduced model and correlation analysis (Taneja et al., arXiv:2310.06191)."))
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    v = sub.add_parser("version", help="print the package version")
    v.set_defaults(func=_version)
    f = sub.add_parser("fe", help="run the full FE model over activation profiles")
    f.add_argument("--profiles", default="all",
                   help="all | NAME,... (Table 4, e.g. L_A0.1,NL10_A1.0) | spec "
                        "(linear:A0=0.6, nonlinear:k=7,A0=0.6) | a CSV file of t,a")
    f.add_argument("--length", default=None,
                   help="the top tendon end's length history (default: isometric): "
                        "ramp:v=-2 (cm/s, from t/T = 0.5) | ramphold:dL=0.5 (cm) | "
                        "sine:amp=0.3,f=2 (a work loop) | isotonic:load=0.5 (N, afterloaded) | "
                        "a CSV file of t,dL (cm, + lengthening)")
    f.add_argument("--config", default=None, help="a TOML file overriding the default model")
    f.add_argument("--out", default="out", help="output folder (default: out)")
    f.add_argument("--steps", type=int, default=None, help="time steps (default: config, 100)")
    f.add_argument("--jobs", type=int, default=None,
                   help="processes (default: the CPUs this process may use); with "
                        "--scheduler local, the workers")
    _cluster_options(f, "all")
    f.set_defaults(func=_fe)
    _study_parser(sub)
    r = sub.add_parser("reproduce", help="the main job: FE sweep, correlations, figures, report")
    r.add_argument("--out", default="out", help="output folder (default: out)")
    r.add_argument("--config", default=None, help="a TOML file overriding the default model")
    r.add_argument("--profiles", default="all", help="profiles (default: all fifteen)")
    r.add_argument("--steps", type=int, default=None, help="time steps (default: config, 100)")
    r.add_argument("--jobs", type=int, default=None,
                   help="processes (default: the CPUs this process may use)")
    r.add_argument("--no-figures", action="store_true", help="skip the figures")
    r.add_argument("--no-rom", action="store_true", help="skip the reduced model")
    r.add_argument("--no-cv", action="store_true", help="skip the ROM's cross-validation")
    r.set_defaults(func=_reproduce)
    rp = sub.add_parser("report", help="analyse OUT/fe and write OUT/report/ (md + html)")
    rp.add_argument("--out", default="out", help="output folder (default: out)")
    rp.add_argument("--config", default=None, help="the configuration the results used")
    rp.add_argument("--no-figures", action="store_true", help="skip the figures")
    rp.set_defaults(func=_report)
    rom = sub.add_parser("rom", help="the reduced-order model")
    rsub = rom.add_subparsers(dest="rom_command", metavar="ROM_COMMAND", required=True)
    tr = rsub.add_parser("train", help="POD + empirical cubature from the FE results under --from")
    tr.add_argument("--from", dest="from_", default="out", help="FE output folder (default: out)")
    tr.add_argument("--train", default=None,
                    help="training profiles (default: the config's [rom] training, six)")
    group = tr.add_mutually_exclusive_group()
    group.add_argument("--modes", type=int, default=None,
                       help="number of POD modes (default: the config's [rom] modes)")
    group.add_argument("--tol", type=float, default=None, help="POD relative tolerance")
    tr.add_argument("--config", default=None, help="the configuration of the FE results")
    tr.add_argument("--lengths", action="store_true",
                    help="train the reduced model of length histories instead (its own FE "
                         "runs under FROM/rom/lengths), and validate it on 40 held-out mixed "
                         "histories")
    tr.add_argument("--jobs", type=int, default=None,
                    help="processes for the FE runs (default: the usable CPUs)")
    tr.set_defaults(func=_rom_train)
    q = sub.add_parser("query", help="one activation profile through the reduced model")
    src = q.add_mutually_exclusive_group()
    src.add_argument("--profile", default=None, help="a Table-4 name or a spec")
    src.add_argument("--csv", default=None, help="a CSV file of t,a")
    q.add_argument("--length", default=None,
                   help="the top tendon end's length history (pennate fe --help): answered "
                        "by the reduced model of length histories (pennate rom train --lengths; "
                        "default OUT/rom/lengths/rom.npz) where it trusts its answer, else by "
                        "the FE")
    q.add_argument("--rom", default=None, help="reduced model file (default: OUT/rom/rom.npz; "
                                               "with --length, OUT/rom/lengths/rom.npz)")
    q.add_argument("--out", default="out", help="output folder (default: out)")
    q.add_argument("--config", default=None, help="the configuration the ROM was trained on")
    q.add_argument("--plot", action="store_true", help="also write a PNG")
    q.add_argument("--verify", action="store_true", help="also run the FE and print the errors")
    q.add_argument("--no-fallback", action="store_true",
                   help="return an untrusted reduced answer (marked, exit status 1) instead of "
                        "running the FE for it")
    q.add_argument("--local", action="store_true",
                   help="answer in this process even when `pennate serve` serves the model")
    q.set_defaults(func=_query, resident=_query_resident)
    sv = sub.add_parser("serve", help="keep a reduced model loaded and answer `pennate query` "
                                      "for it (a resident process: a query in milliseconds)")
    sv.add_argument("--rom", default=None, help="reduced model file (default: OUT/rom/rom.npz)")
    sv.add_argument("--out", default="out", help="output folder of the model (default: out)")
    sv.add_argument("--config", default=None, help="the configuration the ROM was trained on")
    sv.add_argument("--idle", type=float, default=0.0,
                    help="stop after this many seconds without a query (default 0: never)")
    sv.set_defaults(func=_serve)
    _infer_parser(sub)
    ex = sub.add_parser("explore", help="a what-if explorer of the reduced model in the browser")
    ex.add_argument("--rom", default="out/rom/rom.npz",
                    help="reduced model file or output folder (default: out/rom/rom.npz)")
    ex.add_argument("--port", type=int, default=8050, help="port on 127.0.0.1 (default: 8050)")
    ex.set_defaults(func=_explore)
    b = sub.add_parser("bench", help="benchmarks (print tables of measured times)")
    b.add_argument("what", choices=["engine", "fe", "rom"],
                   help="engine: assembly, solve and Newton timings on ~2,000 elements; "
                        "fe: the default-mesh sweep of the fifteen profiles; rom: the reduced "
                        "model under --out against the FE")
    b.add_argument("--out", default="out", help="rom: the output folder with OUT/rom/rom.npz")
    b.add_argument("--batch", type=int, default=1000, help="rom: random profiles in the batch")
    b.add_argument("--validate", action="store_true",
                   help="rom: also measure the trust on the validation set (44 FE runs)")
    b.add_argument("--config", default=None, help="rom: the configuration of the ROM")
    b.add_argument("--elements", type=int, default=2000, help="approximate number of elements")
    b.add_argument("--repeats", type=int, default=20, help="timing repeats")
    b.add_argument("--jobs", type=int, default=None,
                   help="fe: processes (default: the CPUs this process may use)")
    b.add_argument("--profiles", default="all", help="fe: profiles (default: all)")
    b.add_argument("--steps", type=int, default=None, help="fe: time steps (default: config)")
    b.set_defaults(func=_bench)
    return p


def _infer_parser(sub) -> None:
    i = sub.add_parser("infer", help="the force history from measured RoI strains or pressure "
                                     "(through the reduced model) -> OUT/infer/<name>/")
    i.add_argument("--data", required=True,
                   help="CSV: a column t (s) and measured <RoI>_<q> columns, e.g. D_e1,E_e1 "
                        "or A_p, on any time grid inside [0, T]")
    i.add_argument("--columns", default=None,
                   help="use only these columns of the data file (comma-separated)")
    i.add_argument("--noise", default=None, metavar="SPEC",
                   help="measurement noise SDs: strain=0.002,p=0.1 (N/cm²) or per column "
                        "D_e1=0.003; default auto: estimated from the residuals")
    i.add_argument("--rom", default=None, help="reduced model file (default: OUT/rom/rom.npz)")
    i.add_argument("--out", default="out", help="output folder (default: out)")
    i.add_argument("--coefficients", type=int, default=None,
                   help="B-spline coefficients of the activation, 4-40 (default: 12)")
    i.add_argument("--smoothing", type=float, default=None,
                   help="weight of the second-difference penalty (default: 1)")
    i.add_argument("--baseline", type=int, default=0, metavar="N",
                   help="also the ridge baseline, trained on N reduced-model runs of the "
                        "random family (e.g. 200; default: none)")
    i.set_defaults(func=_infer)


def _cluster_options(p: argparse.ArgumentParser, outputs: str) -> None:
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask cluster: its scheduler's address (tcp://host:8786), or "
                        "'local' for a LocalCluster on loopback (default: local processes; "
                        "needs pennate[dask]; on a cluster --out must be shared by all hosts)")
    p.add_argument("--outputs", default=outputs,
                   help="optional files per profile: all | none | any of lines,snapshots,vtu "
                        f"(timeseries.csv and meta.json always; default: {outputs})")


def _study_parser(sub) -> None:
    st = sub.add_parser("study", help="robustness studies (how the findings depend on the "
                                      "model's [choice]s)")
    ssub = st.add_subparsers(dest="study_command", metavar="STUDY_COMMAND", required=True)
    c = ssub.add_parser("choices", help="run the fifteen profiles for variants of [choice]s "
                                        "and score the five claims -> OUT/study/")
    c.add_argument("--vary", action="append", default=None, metavar="KEY=V1,V2,...",
                   help="a configuration key and its values (repeatable), e.g. "
                        "geometry.fibre_length=2.5,3.5 or fibre.sigma_max=25,35; for lhs a "
                        "range LOW,HIGH (default: the geometry [choice]s and fibre.sigma_max)")
    c.add_argument("--design", default="oat",
                   help="oat (one at a time around the defaults) or lhs:N (a Latin hypercube "
                        "of N variants over the ranges); default: oat")
    c.add_argument("--seed", type=int, default=0, help="lhs: the seed of the design")
    c.add_argument("--out", default="out", help="output folder (default: out): OUT/study/")
    c.add_argument("--config", default=None, help="a TOML file: the base configuration")
    c.add_argument("--profiles", default="all", help="profiles (default: all fifteen)")
    c.add_argument("--steps", type=int, default=None, help="time steps (default: config, 100)")
    c.add_argument("--jobs", type=int, default=None,
                   help="processes, or LocalCluster workers (default: the CPUs this process "
                        "may use)")
    c.add_argument("--no-figures", action="store_true", help="skip the figure")
    _cluster_options(c, "lines")
    c.set_defaults(func=_study)
    i = ssub.add_parser("infer", help="force inference from FE-generated measurements with "
                                      "noise: each sensor set against the ridge baseline -> "
                                      "OUT/infer_study/")
    i.add_argument("--out", default="out",
                   help="output folder with the FE results (OUT/fe, OUT/rom/validation/fe) and "
                        "the reduced model (default: out)")
    i.add_argument("--rom", default=None, help="reduced model file (default: OUT/rom/rom.npz)")
    i.add_argument("--profiles", default=None,
                   help="only these profiles (comma-separated folder names; default: all)")
    i.add_argument("--jobs", type=int, default=None,
                   help="processes (default: the CPUs this process may use)")
    i.set_defaults(func=_study_infer)
    n = ssub.add_parser("nonisometric", help="claims 3-5 under shortening, lengthening and "
                                             "work-loop contractions -> OUT/nonisometric/")
    n.add_argument("--out", default="out", help="output folder (default: out)")
    n.add_argument("--config", default=None, help="a TOML file overriding the default model")
    n.add_argument("--steps", type=int, default=None, help="time steps (default: config, 100)")
    n.add_argument("--jobs", type=int, default=None,
                   help="processes (default: the CPUs this process may use)")
    n.add_argument("--no-figures", action="store_true", help="skip the figure")
    _cluster_options(n, "none")
    n.set_defaults(func=_study_nonisometric)


def setup_logging() -> None:
    """Messages (progress, notes, warnings) to stderr, plain; results go to stdout."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(logging.INFO)
    for noisy in ("jax", "absl", "matplotlib", "skfem"):
        logging.getLogger(noisy).setLevel(logging.WARNING)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # --help answers here, before anything heavy is imported
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    resident = getattr(args, "resident", None)  # a resident process may answer: no JAX here
    if resident is not None:
        try:
            status = resident(args)
        except ValueError as err:
            print(f"pennate: error: {err}", file=sys.stderr)
            return 2
        if status is not None:
            return status
    setup_logging()
    from fullfe import enable_compilation_cache

    enable_compilation_cache()
    try:
        return int(args.func(args) or 0)
    except ValueError as err:  # bad input: a clear message, no traceback
        print(f"pennate: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
