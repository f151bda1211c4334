"""``srm run`` and ``srm demo``: start the node graph as child processes and stop it cleanly.

``ros2 launch`` is not available from PyPI, so the launcher starts each node as
``python -m <module> --ros-args ...`` in a process group of its own, prefixes every line a
node prints with its name, forwards ``--params-file`` and extra ``--ros-args`` to every node,
and on Ctrl-C stops the nodes in order (replay first, recorder last so that it records
everything): SIGINT, then SIGTERM and SIGKILL after timeouts. A node that dies on its own
(other than the replay finishing its bag) stops the graph with a non-zero exit code.

This module does not import rclpy; the nodes run in their own interpreters.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from srm_stand.errors import NetworkError, ReplayError, SecurityError
from srm_stand.network import add_launcher_options, graph_environment

__all__ = ['NODES', 'Graph', 'NodeSpec', 'demo_main', 'main']

#: name -> module of every node the launcher knows, in start order (the recorder stops last).
NODES: dict[str, str] = {
    'recorder': 'srm_stand.recorder_node',
    'analysis': 'srm_analysis.analysis_node',
    'flight': 'srm_flight.flight_node',
    'foxglove': 'srm_stand.foxglove_bridge_node',
    'replay': 'srm_stand.replay_node',
    'acquire': 'srm_stand.acquire_node',
}
#: Stop order on shutdown.
STOP_ORDER = ('acquire', 'replay', 'foxglove', 'analysis', 'flight', 'recorder')
SIGINT_TIMEOUT = 10.0
SIGTERM_TIMEOUT = 5.0
DEFAULT_BAG = 'sprm01_233K_violent'


def _root() -> Path:
    return Path(os.environ.get('SRM_ROOT') or Path(__file__).resolve().parents[3])


@dataclass
class NodeSpec:
    """A node to start: display name, module, its own ``--ros-args`` and environment."""

    name: str
    module: str
    ros_args: list[str] = field(default_factory=list)
    #: appended after the forwarded arguments, so they always hold
    final_args: list[str] = field(default_factory=list)
    #: environment variables set for this node only (on top of the launcher's environment)
    env: dict[str, str] = field(default_factory=dict)


class Graph:
    """The running node processes, with prefixed output and ordered shutdown."""

    def __init__(self, specs: Sequence[NodeSpec], forwarded: Sequence[str] = (), *,
                 out: object = None, env: dict[str, str] | None = None) -> None:
        self.specs = list(specs)
        self.forwarded = list(forwarded)
        #: environment variables set for every node (e.g. network/security options)
        self.env = dict(env or {})
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._threads: list[threading.Thread] = []
        self._print_lock = threading.Lock()
        self._out = out or sys.stdout
        self.expected_exit: set[str] = set()
        self.width = max((len(s.name) for s in self.specs), default=6)

    def say(self, text: str, name: str = 'srm') -> None:
        """Print one prefixed line."""
        with self._print_lock:
            print(f'[{name:<{self.width}}] {text}', file=self._out, flush=True)

    def start(self) -> None:
        """Start every node (in the order given)."""
        for spec in self.specs:
            cmd = [sys.executable, '-u', '-m', spec.module, '--ros-args', *spec.ros_args, *self.forwarded,
                   *spec.final_args]
            env = dict(os.environ, **self.env, **spec.env, PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
                                    start_new_session=True)  # Ctrl-C reaches the launcher only
            self.procs[spec.name] = proc
            t = threading.Thread(target=self._pump, args=(spec.name, proc), daemon=True)
            t.start()
            self._threads.append(t)
            self.say(f'started {spec.module} (pid {proc.pid})')

    def _pump(self, name: str, proc: subprocess.Popen[bytes]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            self.say(line.decode(errors='replace').rstrip('\n'), name)

    def poll(self) -> dict[str, int]:
        """Exit codes of the nodes that have exited."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self, names: Sequence[str] | None = None) -> dict[str, int]:
        """Stop nodes in :data:`STOP_ORDER`: SIGINT, then SIGTERM, then SIGKILL; returns exit codes."""
        codes: dict[str, int] = {}
        order = [n for n in STOP_ORDER if n in self.procs] + [n for n in self.procs if n not in STOP_ORDER]
        for name in order:
            if names is not None and name not in names:
                continue
            proc = self.procs[name]
            if proc.poll() is None:
                self.expected_exit.add(name)
                for sig, timeout in ((signal.SIGINT, SIGINT_TIMEOUT), (signal.SIGTERM, SIGTERM_TIMEOUT),
                                     (signal.SIGKILL, None)):
                    proc.send_signal(sig)
                    try:
                        proc.wait(timeout=timeout)
                        break
                    except subprocess.TimeoutExpired:
                        self.say(f'{name} did not stop after {signal.Signals(sig).name} in {timeout:g} s')
            codes[name] = proc.wait()
        return codes

    def join_output(self) -> None:
        """Wait until every node's output has been printed."""
        for t in self._threads:
            t.join(timeout=2.0)


def _check_modules(modules: dict[str, str], notes: list[str]) -> set[str]:
    """Names whose module exists and imports (checked in parallel child interpreters)."""
    procs = {}
    for name, module in modules.items():
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            notes.append(f'{name}: module {module} not found, node not started')
            continue
        procs[name] = subprocess.Popen([sys.executable, '-c', f'import {module}'], stdout=subprocess.DEVNULL,
                                       stderr=subprocess.PIPE, text=True)
    ok = set()
    for name, proc in procs.items():
        _, err = proc.communicate()
        if proc.returncode == 0:
            ok.add(name)
        else:
            last = (err.strip().splitlines() or ['unknown error'])[-1]
            notes.append(f'{name}: module {modules[name]} does not import ({last}), node not started')
    return ok


def _stamp() -> str:
    return datetime.now(UTC).strftime('%Y%m%dT%H%M%SZ')


def _resolve_bag(bag: str) -> Path:
    path = Path(bag)
    if path.exists():
        return path.resolve()
    shipped = _root() / 'bags' / bag
    if shipped.exists():
        return shipped
    raise ReplayError(f"--bag: {bag} not found (neither a path nor a bag in {_root() / 'bags'})")


def _build(args: argparse.Namespace, record: Path | None, notes: list[str]) -> list[NodeSpec]:
    params = ['--params-file', str(Path(args.params_file).resolve())] if args.params_file else []
    specs: list[NodeSpec] = []
    subscribers = 0
    wanted = {name: NODES[name] for name, on in (('recorder', record is not None),
                                                 ('analysis', not args.no_analysis),
                                                 ('flight', not args.no_flight),
                                                 ('foxglove', bool(getattr(args, 'foxglove', False))))
              if on}
    ok = _check_modules(wanted, notes)
    if 'recorder' in ok:
        specs.append(NodeSpec('recorder', NODES['recorder'],
                              [*params, '-p', f'output:={record}', '-p', 'all_topics:=true']))
        subscribers += 1
    if 'analysis' in ok:
        specs.append(NodeSpec('analysis', NODES['analysis'], list(params)))
        subscribers += 1
    if 'flight' in ok:
        specs.append(NodeSpec('flight', NODES['flight'], list(params)))
    if 'foxglove' in ok:
        specs.append(NodeSpec('foxglove', NODES['foxglove'],
                              [*params, '-p', f'port:={int(args.foxglove_port)}']))
    if getattr(args, 'source', None):
        # Live source instead of a bag: the acquisition node publishes the stand topics.
        acquire = [*params, '-p', f'source:={args.source}']
        if subscribers:
            acquire += ['-p', f'wait_for_subscribers:={subscribers}']
        specs.append(NodeSpec('acquire', NODES['acquire'], acquire))
    elif args.bag is not None or not args.no_replay:
        replay = [*params]
        if args.bag is not None:
            replay += ['-p', f'bag:={args.bag}']
        if args.rate is not None:
            replay += ['-p', f'rate:={float(args.rate)}']
        if subscribers:
            # Start playing once the recorder (and analysis) subscribed to the pressure blocks.
            replay += ['-p', f'wait_for_subscribers:={subscribers}',
                       '-p', 'wait_topics:=[/stand/pressure/block]']
        # The replay publishes /clock: it must not follow it (a forwarded use_sim_time:=true).
        specs.append(NodeSpec('replay', NODES['replay'], replay, ['-p', 'use_sim_time:=false']))
    return specs


def _network(args: argparse.Namespace, specs: list[NodeSpec], prog: str) -> dict[str, str] | None:
    """Network mode and DDS Security of the graph, checked before any node starts (docs/network.md).

    Sets each spec's security environment; returns the graph-wide environment, or None after
    printing the one-line error.
    """
    try:
        env, per_node = graph_environment(args, [s.name for s in specs])
    except (NetworkError, SecurityError) as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return None
    for spec in specs:
        spec.env.update(per_node.get(spec.name, {}))
    return env


def _graph_options(p: argparse.ArgumentParser) -> None:
    """Options shared by ``srm run`` and ``srm demo`` (add new graph-wide options here)."""
    p.add_argument('--bag', help='bag to replay (path, or a name in bags/)')
    p.add_argument('--rate', type=float, help='replay rate factor (1 live pace, 0 as fast as possible)')
    p.add_argument('--no-analysis', action='store_true', help='do not start the analysis node')
    p.add_argument('--no-flight', action='store_true', help='do not start the flight node')
    _foxglove_options(p)
    p.add_argument('--params-file', metavar='FILE', help='ROS params file given to every node '
                   '(sections /** or node names: replay_node, recorder, ...)')
    add_launcher_options(p)  # --network, --discovery-server, --network-interface, --security


def _parser(prog: str) -> argparse.ArgumentParser:
    """The ``srm run`` parser."""
    p = argparse.ArgumentParser(prog=prog,
                                description='Start the srm-stand node graph (see docs/launcher.md).',
                                epilog="Arguments after '--' are passed to every node inside --ros-args.")
    _graph_options(p)
    rec = p.add_mutually_exclusive_group()
    rec.add_argument('--record', metavar='DIR', help='record every topic into this new bag directory '
                     '(default runs/<UTC stamp>_<bag>/)')
    rec.add_argument('--no-record', action='store_true', help='do not start the recorder')
    p.add_argument('--no-replay', action='store_true', help='do not start the replay node (live stand)')
    p.add_argument('--source', metavar='URL', help='live DAQ source instead of a bag: tcp://HOST:PORT, '
                   'udp://HOST:PORT or a growing CSV/TSV/TDMS file (srm acquire, docs/acquisition.md)')
    return p


def _demo_parser() -> argparse.ArgumentParser:
    """The ``srm demo`` parser: the graph options with demo defaults, plus ``--grace``/``--no-report``."""
    p = argparse.ArgumentParser(prog='srm demo', description=demo_main.__doc__)
    _graph_options(p)
    p.set_defaults(bag=DEFAULT_BAG, rate=1.0, no_replay=False)
    p.add_argument('--grace', type=float, default=2.0,
                   help='seconds the other nodes get to flush after the replay ends (default 2)')
    p.add_argument('--no-report', action='store_true', help='do not write the HTML run report at the end')
    for action in p._actions:  # the demo's own defaults in its help
        if action.dest == 'bag':
            action.help = f'shipped bag name or path (default {DEFAULT_BAG})'
        elif action.dest == 'rate':
            action.help = 'replay rate factor (default 1.0 = live pace; 0 = as fast as possible)'
    return p


def _foxglove_options(p: argparse.ArgumentParser) -> None:
    p.add_argument('--foxglove', action='store_true',
                   help='serve the topics to the Foxglove app over WebSocket (docs/foxglove.md)')
    p.add_argument('--foxglove-port', type=int, default=8765, metavar='PORT',
                   help='Foxglove WebSocket port on 127.0.0.1 (default 8765)')


def _split(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    argv = list(argv)
    if '--' in argv:
        i = argv.index('--')
        fwd = argv[i + 1:]
        if fwd[:1] == ['--ros-args']:
            fwd = fwd[1:]
        return argv[:i], fwd
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i + 1:]
    return argv, []


def _run_graph(graph: Graph, *, stop_after_replay: float | None) -> int:
    """Supervise until Ctrl-C, a node dying, or (demo) the replay finishing; returns the exit code."""
    interrupted = threading.Event()

    def on_sigint(_sig: int, _frame: object) -> None:
        interrupted.set()

    previous = signal.signal(signal.SIGINT, on_sigint)
    prev_term = signal.signal(signal.SIGTERM, on_sigint)
    rc = 0
    try:
        graph.start()
        replay_done = None
        while not interrupted.is_set():
            time.sleep(0.1)
            exited = graph.poll()
            if 'replay' in exited and replay_done is None and exited['replay'] == 0:
                replay_done = time.monotonic()
                graph.expected_exit.add('replay')
                graph.say('replay finished' + ('' if stop_after_replay is not None else
                                               '; the other nodes keep running (Ctrl-C to stop)'))
            dead = {n: c for n, c in exited.items() if n not in graph.expected_exit}
            if dead:
                for n, c in dead.items():
                    graph.say(f'{n} exited unexpectedly with code {c}; stopping the graph')
                rc = 1
                break
            if (replay_done is not None and stop_after_replay is not None
                    and time.monotonic() - replay_done >= stop_after_replay):
                break
            if replay_done is not None and len(exited) == len(graph.procs):
                break
        if interrupted.is_set():
            graph.say('Ctrl-C: stopping the nodes (recorder last)')
    finally:
        signal.signal(signal.SIGINT, on_sigint)  # a second Ctrl-C must not kill the launcher mid-stop
        codes = graph.stop()
        graph.join_output()
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, prev_term)
    bad = {n: c for n, c in codes.items() if c not in (0, -signal.SIGINT, 130) and n in graph.expected_exit
           and c != -signal.SIGTERM}
    for n, c in bad.items():
        graph.say(f'{n} exited with code {c} while stopping')
    return rc or (1 if bad else 0)


def main(argv: Sequence[str] | None = None) -> int:
    """``srm run``: start replay, analysis, flight and recorder nodes; Ctrl-C stops them."""
    own, forwarded = _split(sys.argv[1:] if argv is None else argv)
    parser = _parser('srm run')
    args = parser.parse_args(own)
    try:
        if args.source and args.bag is not None:
            raise ReplayError('--source and --bag: give one (a live source or a bag to replay)')
        if args.bag is not None:
            args.bag = str(_resolve_bag(args.bag))
        if args.params_file and not Path(args.params_file).is_file():
            raise ReplayError(f'--params-file: {args.params_file} not found')
    except ReplayError as exc:
        parser.exit(2, f'srm run: error: {exc}\n')
    record = None
    if not args.no_record:
        name = Path(args.bag).name if args.bag else 'live'
        record = Path(args.record) if args.record else _root() / 'runs' / f'{_stamp()}_{name}'
        record = record.resolve()
        record.parent.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []
    try:
        specs = _build(args, record, notes)
    except KeyboardInterrupt:  # Ctrl-C while checking the node modules: nothing started yet
        print('srm run: interrupted before any node started', file=sys.stderr)
        return 130
    net_env = _network(args, specs, 'srm run')
    if net_env is None:
        return 2
    graph = Graph(specs, forwarded, env=net_env)
    for note in notes:
        graph.say(note)
    if not specs:
        graph.say('no node to start')
        return 2
    graph.say('nodes: ' + ', '.join(s.name for s in specs) + (f'; recording to {record}' if record else ''))
    return _run_graph(graph, stop_after_replay=None)


def _summary(run_dir: Path) -> str:
    from srm_stand.bag_io import open_reader

    reader = open_reader(run_dir)
    try:
        counts = {c.topic: c.msgcount for c in reader.connections}
    finally:
        reader.close()
    return ', '.join(f'{t} {n}' for t, n in sorted(counts.items()))


def demo_main(argv: Sequence[str] | None = None) -> int:
    """``srm demo``: replay a shipped firing through the whole graph into runs/<UTC stamp>_<bag>/."""
    parser = _demo_parser()
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        bag = _resolve_bag(args.bag)
        if args.params_file and not Path(args.params_file).is_file():
            raise ReplayError(f'--params-file: {args.params_file} not found')
    except ReplayError as exc:
        parser.exit(2, f'srm demo: error: {exc}\n')
    run_dir = (_root() / 'runs' / f'{_stamp()}_{bag.name}').resolve()
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    pace = ('live pace' if args.rate == 1.0
            else 'as fast as possible' if args.rate == 0 else f'{args.rate:g}x')
    args.bag = str(bag)
    notes: list[str] = []
    try:
        specs = _build(args, run_dir, notes)
    except KeyboardInterrupt:  # Ctrl-C while checking the node modules: nothing started yet
        print('srm demo: interrupted before any node started', file=sys.stderr)
        return 130
    net_env = _network(args, specs, 'srm demo')
    if net_env is None:
        return 2
    graph = Graph(specs, env=net_env)
    for note in notes:
        graph.say(note)
    if 'recorder' not in {s.name for s in specs}:
        graph.say('the recorder node is not available: nothing would be recorded')
        return 2
    graph.say(f'demo: replaying {bag.name} at rate {args.rate:g} ({pace}) through '
              + ', '.join(s.name for s in specs) + f'; recording to {run_dir}')
    rc = _run_graph(graph, stop_after_replay=args.grace)
    if not (run_dir / 'metadata.yaml').exists():
        print(f'srm demo: no recording in {run_dir}', file=sys.stderr)
        return rc or 1
    print(run_dir)
    print(f'recorded: {_summary(run_dir)}')
    if not args.no_report:
        from srm_analysis.report import make_report

        page = make_report(run_dir, run_dir.parent / f'{run_dir.name}_report')
        print(f'report: {page}')
    return rc
