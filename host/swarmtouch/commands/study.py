"""``swarmtouch study run`` and ``swarmtouch study analyze``: the paper's tactile-pattern
recognition experiment on the glove (or its emulator), and its statistics."""

from __future__ import annotations

import argparse
import json
import logging
import secrets
import sys
from datetime import datetime
from pathlib import Path

from swarmtouch.commands.glove_connection import CommandError, add_connection_options, link_config
from swarmtouch.figures import add_figure_options
from swarmtouch.links.glove.link import GloveConnectError
from swarmtouch.links.glove.config import parse_glove_config
from swarmtouch.links.glove.patterns import PatternFileError, load_custom_patterns
from swarmtouch.paramsets import ConfigError
from swarmtouch.signals import Interrupts

GROUP = "study"

RUN_HELP = """\
Plays each pattern `--repeats` times in a randomised order (every pattern equally often, never
twice in a row) and records one key per answer, with the response time from the pattern's onset.
Every answer is saved at once in DATA_DIR/SUBJECT_SESSION.csv: a crash, Ctrl-C or `q` loses
nothing, and `--resume` continues with the next trial in the same order.

Keys: one per pattern (shown on screen), p pauses (an unanswered trial is played again), q stops.

  swarmtouch study run --subject S01 --sim                      # a dry run on the glove emulator
  swarmtouch study run --subject S01 --port /dev/ttyACM0        # the glove on USB
  swarmtouch study run --subject S01 --pattern-file new.toml --patterns CD,EI-stronger,EC --xbee \\
      --port /dev/ttyUSB0 --remote 0013A20040A1B2C3
  swarmtouch study run --subject S01 --resume --port /dev/ttyACM0
"""

ANALYZE_HELP = """\
FILES are session CSVs (a directory stands for the .csv files in it; practice blocks,
*.practice.csv, are never analysed). Prints the report in Markdown (or JSON with --json);
with --out it also writes report.md, results.json and the confusion and recognition figures
there (and confusion.tex with --latex).

  swarmtouch study analyze study-data/ --out study-report
  swarmtouch study analyze study-data/ --out paper --format pdf,png --style paper --latex
  swarmtouch study analyze study-data/*.csv --json --correction bonferroni
"""

_PLAN_OPTIONS = ("patterns", "pattern_file", "keys", "repeats", "seed", "order")


def register(subparsers: argparse._SubParsersAction) -> None:
    from swarmtouch.study.analysis import CORRECTIONS
    from swarmtouch.study.design import ORDER_MODES

    run = subparsers.add_parser("run", help="run the tactile-pattern recognition experiment with a participant",
                                description=RUN_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("--subject", required=True, help="participant id (letters, digits, _ . -)")
    run.add_argument("--session", default="1", help="session name, for a participant's later sessions (default 1)")
    run.add_argument("--data-dir", type=Path, default=Path("study-data"), help="where sessions are saved "
                                                                              "(default ./study-data)")
    run.add_argument("--resume", action="store_true", help="continue this subject's session where it stopped")
    design = run.add_argument_group("what is presented (fixed when a session starts)")
    design.add_argument("--patterns", help="comma-separated names, in the order of their keys (default: the six "
                                           "built-ins, or every pattern of --pattern-file)")
    design.add_argument("--pattern-file", type=Path, help="custom patterns (TOML, as `swarmtouch glove define`); "
                                                          "they are uploaded to the glove first")
    design.add_argument("--keys", help="this participant's answer keys: one per pattern in order ('asdjkl'), a "
                                       "mapping ('CD=a,CI=s,...'), or 'rotate' (1, 2, 3, ... shifted by the "
                                       "--counterbalance number); default 1, 2, 3, ...")
    design.add_argument("--repeats", type=int, help="presentations of each pattern (default 10, as in the paper)")
    design.add_argument("--seed", type=int, help="seed of the trial order (default: a random one, saved)")
    design.add_argument("--order", choices=ORDER_MODES, help="shuffled: one random sequence (default); blocked: "
                                                             "each pattern once per block; latin: blocks from the "
                                                             "rows of a balanced Latin square")
    design.add_argument("--counterbalance", type=int, metavar="N",
                        help="the participant's counterbalancing number, from 1: the Latin square's first row and "
                             "the --keys rotate shift (default: the number the subject id ends in)")
    design.add_argument("--practice", type=int, default=0, metavar="N",
                        help="a scored practice block of N trials (answers shown) before the trials, saved to "
                             "SUBJECT_SESSION.practice.csv and never analysed")
    pacing = run.add_argument_group("pacing")
    pacing.add_argument("--training", action=argparse.BooleanOptionalAction,
                        help="feel each pattern with its name first (default: yes for a new session, no on --resume)")
    pacing.add_argument("--iti-ms", type=int, default=1500, help="from a pattern's end to the next onset (default 1500)")
    pacing.add_argument("--feedback", action="store_true", help="show the right answer after each trial")
    sim = run.add_argument_group("dry run")
    sim.add_argument("--sim", action="store_true", help="run on the glove emulator instead of a glove "
                                                        "(with --xbee: behind emulated XBee modules)")
    sim.add_argument("--sim-motor-log", type=Path, help="with --sim: write every motor change to this CSV")
    add_connection_options(run)
    run.set_defaults(func=run_study)

    analyze = subparsers.add_parser("analyze", help="confusion matrix, recognition rates, ANOVA and t-tests",
                                    description=ANALYZE_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    analyze.add_argument("files", nargs="+", type=Path, metavar="FILES")
    analyze.add_argument("--out", type=Path, help="write report.md and the PNG plots into this directory")
    analyze.add_argument("--json", action="store_true", help="print the results as JSON instead of Markdown")
    analyze.add_argument("--correction", choices=CORRECTIONS, default="holm",
                         help="multiple-comparison correction of the paired t-tests (default holm)")
    analyze.add_argument("--alpha", type=float, default=0.05, help="significance level (default 0.05)")
    analyze.add_argument("--paper-method", action="store_true",
                         help="also compute the statistics the way the paper did (between-subjects ANOVA, "
                              "one-tailed t-tests), to compare with its F(5, 30) = 3.09")
    analyze.add_argument("--no-plots", action="store_true", help="with --out: skip the figures")
    analyze.add_argument("--latex", action="store_true", help="the confusion matrix as a LaTeX table: with --out "
                                                              "in confusion.tex, else printed instead of Markdown")
    add_figure_options(analyze)
    analyze.set_defaults(func=analyze_study)


# ---------------------------------------------------------------------------------- run


def _new_plan(args: argparse.Namespace):
    from swarmtouch.study.design import trial_order
    from swarmtouch.study.patterns import resolve_keys, study_patterns
    from swarmtouch.study.session import SessionPlan
    from swarmtouch.study.sitting import counterbalance_number, practice_order

    repeats = 10 if args.repeats is None else args.repeats
    if repeats < 1:
        raise CommandError(f"--repeats {repeats}: give at least 1", 2)
    if args.practice < 0:
        raise CommandError(f"--practice {args.practice}: give a number of trials (0 for none)", 2)
    custom = load_custom_patterns(args.pattern_file) if args.pattern_file is not None else []
    names = None if args.patterns is None else [n for n in (s.strip() for s in args.patterns.split(",")) if n]
    mode = args.order or "shuffled"
    number = counterbalance_number(args.subject, args.counterbalance)
    if mode == "latin" and number is None:
        raise CommandError(f"--order latin needs the participant's --counterbalance number (subject "
                           f"{args.subject!r} does not end in one)", 2)
    keys = resolve_keys(args.keys, names or [p.name for p in study_patterns(None, custom)], number)
    patterns = study_patterns(names, custom, keys)
    seed = secrets.randbelow(2 ** 31) if args.seed is None else args.seed
    pattern_names = [p.name for p in patterns]
    order = trial_order(pattern_names, repeats, seed, mode, row=(number or 1) - 1)
    return SessionPlan(args.subject, args.session, seed, repeats, mode, order, patterns,
                       datetime.now().astimezone().isoformat(timespec="seconds"), counterbalance=number,
                       practice_order=practice_order(pattern_names, args.practice, seed))


def _check_resume_options(args: argparse.Namespace, plan) -> None:
    from swarmtouch.study.patterns import resolve_keys

    given = {"repeats": plan.repeats, "seed": plan.seed, "order": plan.order_mode, "counterbalance": plan.counterbalance}
    for option, planned in given.items():
        value = getattr(args, option)
        if value is not None and value != planned:
            raise CommandError(f"--{option} {value}: this session was planned with {planned}; drop the option to "
                               "resume it, or start another --session", 2)
    if args.patterns is not None:
        names = [n.strip().upper() for n in args.patterns.split(",") if n.strip()]
        if names != [p.name.upper() for p in plan.patterns]:
            raise CommandError(f"--patterns {args.patterns}: this session was planned with "
                               f"{','.join(p.name for p in plan.patterns)}; drop the option to resume it", 2)
    keys = resolve_keys(args.keys, [p.name for p in plan.patterns], plan.counterbalance) if args.keys else None
    if keys is not None and keys.lower() != "".join(p.key for p in plan.patterns):
        raise CommandError(f"--keys {args.keys}: this session uses {''.join(p.key for p in plan.patterns)}; "
                           "drop the option to resume it", 2)


def _open_log(args: argparse.Namespace, csv_path: Path, plan_path: Path):
    from swarmtouch.study.session import SessionLog

    if args.resume:
        log = SessionLog.resume(csv_path, plan_path)
        _check_resume_options(args, log.plan)
        for note in log.notes:
            print(f"note: {note}", file=sys.stderr)
        if args.pattern_file is not None:
            print("note: --pattern-file is ignored on --resume: the session plays the patterns saved in its plan",
                  file=sys.stderr)
        return log
    return None


def _glove_config(args: argparse.Namespace, sim_settings: dict | None):
    if sim_settings is None:
        return link_config(args)
    try:
        return parse_glove_config(sim_settings)
    except ConfigError as exc:
        raise CommandError(str(exc)) from None


def _check_sim_options(args: argparse.Namespace) -> None:
    if args.sim:
        clashing = [f"--{name.replace('_', '-')}" for name in ("port", "remote", "config", "baud")
                    if getattr(args, name) is not None]
        if clashing:
            raise CommandError(f"--sim runs on the glove emulator: drop {', '.join(clashing)}", 2)
    elif args.sim_motor_log is not None:
        raise CommandError("--sim-motor-log needs --sim", 2)


def run_study(args: argparse.Namespace) -> int:
    """``swarmtouch study run``."""
    from swarmtouch.study.patterns import StudyPatternError
    from swarmtouch.study.session import SessionError

    logging.basicConfig(level=logging.WARNING, format="  %(levelname)s: %(message)s")
    try:
        return _run(args)
    except CommandError as exc:
        print(f"swarmtouch study: {exc}", file=sys.stderr)
        return exc.code
    except (PatternFileError, StudyPatternError, SessionError, ValueError) as exc:
        print(f"swarmtouch study: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # before the session's own handler is in place (while connecting)
        print("swarmtouch study: interrupted before the first trial", file=sys.stderr)
        return 130


def _run(args: argparse.Namespace) -> int:
    from swarmtouch.study.session import SessionLog, session_paths
    from swarmtouch.study.sitting import append_to_plan, glove_facts, sitting, with_first_sitting

    _check_sim_options(args)
    if args.iti_ms < 0:
        raise CommandError("--iti-ms must be at least 0", 2)
    csv_path, plan_path = session_paths(args.data_dir, args.subject, args.session)
    log = _open_log(args, csv_path, plan_path)
    plan = log.plan if log is not None else _new_plan(args)  # pattern errors are reported before connecting
    if log is None:
        for path in (csv_path, plan_path):
            if path.exists():
                raise CommandError(f"{path} exists: continue that session with --resume, or start another with "
                                   "--session NAME (nothing was changed)", 2)
    elif log.done:
        log.close()
        print(f"{csv_path}: all {len(plan.order)} trials are recorded already; nothing to resume")
        return 0
    simulated = None
    stimulus = None
    try:
        settings = None
        if args.sim:
            from swarmtouch_sim.study_glove import SimulatedGlove

            simulated = SimulatedGlove(xbee=args.xbee, api_mode=args.api_mode or 2, motor_log=args.sim_motor_log)
            try:
                settings = simulated.start()
            except RuntimeError as exc:
                raise CommandError(f"the glove emulator did not start: {exc}") from None
        stimulus, identity = _connect(_glove_config(args, settings), plan.patterns)
        record = sitting(args.iti_ms, args.feedback, glove_facts(stimulus, identity), len(plan.practice_order))
        if log is None:  # only now: a glove that cannot be reached leaves no half-started session behind
            log = SessionLog.create(csv_path, plan_path, with_first_sitting(plan, record))
        else:
            append_to_plan(plan_path, "resumed", {**record, "first_trial": log.next_trial})
        where = simulated.describe() if simulated is not None else stimulus.describe()
        return _session(args, log, stimulus, where, plan_path)
    finally:
        if stimulus is not None:
            stimulus.close()
        if log is not None:
            log.close()
        if simulated is not None:
            simulated.close()


def _connect(config, patterns):
    from swarmtouch.study.stimulus import GloveStimulus, StimulusError

    stimulus = GloveStimulus(config, patterns)
    try:
        identity = stimulus.connect()
    except GloveConnectError as exc:
        raise CommandError(str(exc)) from None
    except StimulusError as exc:
        stimulus.close()
        raise CommandError(str(exc)) from None
    return stimulus, identity


def _session(args: argparse.Namespace, log, stimulus, where: str, plan_path: Path) -> int:
    from swarmtouch.study.keys import KeyInput
    from swarmtouch.study.runner import RunOptions, StudyRunner, StudyStopped
    from swarmtouch.study.sitting import TrainingLog, open_practice, training_path

    plan = log.plan
    total = len(plan.order)
    starting = "resuming at" if log.completed else "starting with"
    print(f"SwarmTouch tactile study: subject {plan.subject}, session {plan.session}, {len(plan.patterns)} patterns x "
          f"{plan.repeats} = {total} trials ({plan.order_mode} order, seed {plan.seed}), {starting} trial "
          f"{log.next_trial}; glove: {where}; saving to {log.csv_path}", flush=True)
    with Interrupts() as interrupts:
        stop = interrupts.event
        training = args.training if args.training is not None else not log.completed
        training_log = TrainingLog(training_path(log.csv_path), plan_path) if training else None
        practice = open_practice(log.csv_path, plan)
        try:
            with KeyInput(sys.stdin.fileno()) as keys:
                runner = StudyRunner(stimulus, log, keys, sys.stdout, RunOptions(iti_ms=args.iti_ms, feedback=args.feedback),
                                     stop, training_log=training_log)
                if training_log is not None:
                    try:
                        runner.train()
                    finally:
                        training_log.close()
                if practice is not None:
                    try:
                        runner.run_practice(practice)
                    finally:
                        practice.close()
                runner.run_trials()
        except StudyStopped as exc:
            print(f"\nstopped ({exc}) with {len(log.completed)} of {total} trials recorded in {log.csv_path}. Continue "
                  f"with: swarmtouch study run --subject {plan.subject} --session {plan.session} --data-dir "
                  f"{args.data_dir} --resume (and the glove's options)", file=sys.stderr)
            return 130 if interrupts.count else 1
    correct = sum(r.correct for r in log.completed)
    print(f"all {total} trials recorded in {log.csv_path} ({correct} correct). "
          f"Analyse with: swarmtouch study analyze {log.csv_path.parent}")
    return 0


# ---------------------------------------------------------------------------------- analyze


def analyze_study(args: argparse.Namespace) -> int:
    """``swarmtouch study analyze``."""
    from swarmtouch.figures import FigureOptionError, options_from_args
    from swarmtouch.paramsets import ConfigError, Range, check_output_dir
    from swarmtouch.study.analysis import analyze
    from swarmtouch.study.report import latex_confusion, markdown_report, write_report
    from swarmtouch.study.statistics import study_statistics
    from swarmtouch.study.trials import StudyDataError, load_trials

    alpha = Range(gt=0, lt=1, note="a significance level, e.g. 0.05")
    if not alpha.contains(args.alpha):
        print(f"swarmtouch study analyze: {alpha.message('--alpha', args.alpha)}", file=sys.stderr)
        return 2
    try:
        options = options_from_args(args)
    except FigureOptionError as exc:  # a usage error, like --alpha
        print(f"swarmtouch study analyze: {exc}", file=sys.stderr)
        return 2
    notes: list[str] = []
    try:
        if args.out is not None:
            check_output_dir(args.out, "--out")
        trials = load_trials(args.files, notes)
        result = analyze(trials, correction=args.correction, alpha=args.alpha, paper_method=args.paper_method,
                         notes=notes)
        statistics = study_statistics(result)
    except (StudyDataError, ConfigError, ValueError) as exc:
        print(f"swarmtouch study analyze: {exc}", file=sys.stderr)
        return 1
    results = {**result.to_dict(), "statistics": statistics.to_dict()}
    if args.out is not None:
        try:
            report = write_report(result, args.out, plots=not args.no_plots, statistics=statistics, options=options,
                                  latex=args.latex)
            (args.out / "results.json").write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
        except OSError as exc:
            print(f"swarmtouch study analyze: --out: cannot write {exc.filename or args.out} ({exc.strerror}); "
                  "choose a writable directory", file=sys.stderr)
            return 1
        figures = "" if args.no_plots else f" with confusion and recognition ({', '.join(options.formats)})"
        print(f"wrote {report}{figures}{', confusion.tex' if args.latex else ''} and results.json", file=sys.stderr)
    if args.json:
        print(json.dumps(results, indent=1))
    elif args.latex and args.out is None:
        print(latex_confusion(result), end="")
    else:
        print(markdown_report(result, statistics=statistics))
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    return 0
