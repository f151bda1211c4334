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
import json
import math
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from srm_stand import stop_signals, topics
from srm_stand.errors import NetworkError, ReplayError, SecurityError
from srm_stand.graph_check import account, check_remaps, format_table, parse_remaps_args
from srm_stand.network import add_launcher_options, graph_environment
from srm_stand.node_boot import IMPORT_FAILED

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
#: signals that stop the graph (SIGHUP: the terminal or SSH session closed)
STOP_SIGNALS = stop_signals.STOP_SIGNALS
#: launcher name -> ROS node name (readiness reports, statistics)
ROS_NAMES = {'recorder': 'recorder', 'analysis': 'analysis_node', 'flight': 'flight',
             'foxglove': 'foxglove_bridge', 'replay': 'replay_node', 'acquire': 'acquire_node'}
#: nodes whose work the launcher waits for after the replay (their statistics say done)
WORKERS = ('analysis', 'flight')
#: at most this long after the replay for them to be done, s
DONE_TIMEOUT = 10.0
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
        #: this graph's id in every node's readiness report (``SRM_GRAPH_ID``): the start-up
        #: barrier ignores the nodes of another graph in the same ROS domain
        self.graph_id = secrets.token_hex(6)

    def say(self, text: str, name: str = 'srm') -> None:
        """Print one prefixed line."""
        with self._print_lock:
            print(f'[{name:<{self.width}}] {text}', file=self._out, flush=True)

    def start(self, stop: threading.Event | None = None) -> None:
        """Start every node (in the order given); stops early when ``stop`` is set.

        Each node runs under :mod:`srm_stand.node_boot`, which makes it die with the
        launcher (``PR_SET_PDEATHSIG``) and exit quietly on a signal while it imports.
        """
        for spec in self.specs:
            if stop is not None and stop.is_set():
                return
            cmd = [sys.executable, '-u', '-m', 'srm_stand.node_boot', spec.module, '--ros-args',
                   *spec.ros_args, *self.forwarded, *spec.final_args]
            env = dict(os.environ, **self.env, **spec.env, PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0',
                       SRM_LAUNCHER_PID=str(os.getpid()), SRM_GRAPH_ID=self.graph_id)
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

    def stop(self, names: Sequence[str] | None = None,
             finished: Callable[[str], bool] | None = None) -> dict[str, int]:
        """Stop the nodes, the recorder last: SIGINT, then SIGTERM, then SIGKILL; returns exit codes.

        Every node but the recorder is signalled at once (in :data:`STOP_ORDER`) and waited
        for; the recorder is stopped only when they have all exited (or ``finished(name)``
        says a node has published its last message and seen it acknowledged), so it records
        everything they published.
        """
        codes: dict[str, int] = {}
        order = [n for n in STOP_ORDER if n in self.procs] + [n for n in self.procs if n not in STOP_ORDER]
        order = [n for n in order if names is None or n in names]
        def done(name: str) -> bool:
            return self.procs[name].poll() is not None or (finished is not None and finished(name))

        for stage in ([n for n in order if n != 'recorder'], [n for n in order if n == 'recorder']):
            running = [n for n in stage if self.procs[n].poll() is None]
            self.expected_exit.update(running)
            for sig, timeout in ((signal.SIGINT, SIGINT_TIMEOUT), (signal.SIGTERM, SIGTERM_TIMEOUT),
                                 (signal.SIGKILL, None)):
                if not running:
                    break
                for name in running:
                    proc = self.procs[name]
                    # A node still in interpreter start-up (node_boot has no handlers yet) would print a
                    # KeyboardInterrupt traceback on SIGINT; SIGTERM ends it silently instead.
                    first = sig == signal.SIGINT and not _handles(proc.pid, signal.SIGTERM)
                    proc.send_signal(signal.SIGTERM if first else sig)
                t_end = math.inf if timeout is None else time.monotonic() + timeout
                while running and time.monotonic() < t_end:
                    running = [n for n in running if not done(n)]
                    time.sleep(0.01)
                if running:
                    self.say(f'{", ".join(running)} did not stop after {signal.Signals(sig).name} '
                             f'in {timeout:g} s')
        for name in order:  # the nodes that had finished exit meanwhile
            codes[name] = self._reap(name)
        return codes

    def _reap(self, name: str) -> int:
        proc = self.procs[name]
        try:
            return proc.wait(timeout=SIGINT_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()

    def join_output(self) -> None:
        """Wait until every node's output has been printed."""
        for t in self._threads:
            t.join(timeout=2.0)


def _handles(pid: int, sig: int) -> bool:
    """True if process ``pid`` has a handler of its own for ``sig`` (``/proc/PID/status`` SigCgt)."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('SigCgt:'):
                return bool(int(line.split()[1], 16) & (1 << (int(sig) - 1)))
    except (OSError, ValueError):
        pass
    return True  # no /proc: assume the node handles it


def _check_modules(modules: dict[str, str], notes: list[str]) -> set[str]:
    """Names whose module exists (found without importing it: the node imports it once).

    A module that exists but does not import makes its node exit with
    :data:`srm_stand.node_boot.IMPORT_FAILED` and one line saying why; the launcher then
    stops the graph (checking the imports beforehand in child interpreters cost seconds).
    """
    ok = set()
    for name, module in modules.items():
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        if found:
            ok.add(name)
        else:
            notes.append(f'{name}: module {module} not found, node not started')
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


def bag_topics(bag: str | Path) -> dict[str, str]:
    """Topic -> type of the topics of a bag that hold messages ({} if it cannot be read).

    Read from the bag's ``metadata.yaml`` when it has one (fast: no storage plugin).
    """
    from srm_stand.bag_io import normalize_type

    meta = Path(bag) / 'metadata.yaml'
    try:
        import yaml

        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        return {t['topic_metadata']['name']: normalize_type(t['topic_metadata']['type'])
                for t in info['topics_with_message_count'] if t.get('message_count')}
    except (OSError, KeyError, TypeError, ValueError, ImportError):
        pass  # no or odd metadata: ask the reader
    from srm_stand.bag_io import open_reader

    try:
        reader = open_reader(bag)
    except Exception:  # the replay node reports an unreadable bag in one line
        return {}
    try:
        return {c.topic: normalize_type(c.msgtype) for c in reader.connections if c.msgcount}
    finally:
        reader.close()


def _build(args: argparse.Namespace, record: Path | None, notes: list[str],
           stats_dir: Path | None = None) -> list[NodeSpec]:
    params = ['--params-file', str(Path(args.params_file).resolve())] if args.params_file else []
    specs: list[NodeSpec] = []
    subscribers = 0
    in_bag = bag_topics(args.bag) if args.bag is not None and not getattr(args, 'source', None) else {}
    if in_bag:  # pressure as FluidPressure / Float64(MultiArray): the replay plays it as SampleBlocks
        from srm_stand.pressure_sources import replayable_pressure_topic

        if replayable_pressure_topic(args.bag, in_bag) is not None:
            in_bag[topics.STAND_PRESSURE_BLOCK.name] = 'srm_interfaces/msg/SampleBlock'
    no_analysis, no_flight = args.no_analysis, args.no_flight
    for name, topic, off in (('analysis', topics.STAND_PRESSURE_BLOCK.name, no_analysis),
                             ('flight', topics.STAND_THRUST_BLOCK.name, no_flight)):
        if in_bag and not off and topic not in in_bag:
            notes.append(f'{name}: {Path(args.bag).name} has no {topic}: nothing for the {name} node, '
                         'not started')
            no_analysis = no_analysis or name == 'analysis'
            no_flight = no_flight or name == 'flight'
    wanted = {name: NODES[name] for name, on in (('recorder', record is not None),
                                                 ('analysis', not no_analysis),
                                                 ('flight', not no_flight),
                                                 ('foxglove', bool(getattr(args, 'foxglove', False))))
              if on}
    ok = _check_modules(wanted, notes)

    def stats(name: str) -> list[str]:
        return ['-p', f'graph_stats_file:={stats_dir / name}.json'] if stats_dir is not None else []

    if 'recorder' in ok:
        specs.append(NodeSpec('recorder', NODES['recorder'],
                              [*params, '-p', f'output:={record}', '-p', 'all_topics:=true',
                               '-p', 'graph_topics:=true', *stats('recorder')]))
        subscribers += 1
    if 'analysis' in ok:
        specs.append(NodeSpec('analysis', NODES['analysis'], [*params, *stats('analysis')]))
        subscribers += 1
    if 'flight' in ok:
        specs.append(NodeSpec('flight', NODES['flight'], [*params, *stats('flight')]))
    if 'foxglove' in ok:
        specs.append(NodeSpec('foxglove', NODES['foxglove'],
                              [*params, '-p', f'port:={int(args.foxglove_port)}']))
    if getattr(args, 'source', None):
        # Live source instead of a bag: the acquisition node publishes the stand topics.
        acquire = [*params, '-p', f'source:={args.source}']
        # The replay's start-up barrier: the source is opened once every node is up and matched.
        waits = [ROS_NAMES[sp.name] for sp in specs if sp.name in ('recorder', *WORKERS)]
        if waits:
            acquire += ['-p', f'graph_wait_nodes:=[{",".join(waits)}]']
        if any(sp.name == 'recorder' for sp in specs):
            acquire += ['-p', 'graph_recorder:=recorder']
        acquire += stats('acquire')
        specs.append(NodeSpec('acquire', NODES['acquire'], acquire))
    elif args.bag is not None or not args.no_replay:
        replay = [*params]
        if args.bag is not None:
            replay += ['-p', f'bag:={args.bag}']
        if args.rate is not None:
            replay += ['-p', f'rate:={float(args.rate)}']
        if getattr(args, 'pressure_unit', None):
            replay += ['-p', f'pressure_unit:={args.pressure_unit}']
        if getattr(args, 'no_plausibility', False):
            replay += ['-p', 'pressure_plausibility:=false']
        # Start-up barrier: play once every node is up and every subscription matched.
        waits = [ROS_NAMES[sp.name] for sp in specs if sp.name in ('recorder', *WORKERS)]
        if waits:
            replay += ['-p', f'graph_wait_nodes:=[{",".join(waits)}]']
        if any(sp.name == 'recorder' for sp in specs):
            replay += ['-p', 'graph_recorder:=recorder']
        extra = [f'{t}={n}' for t, n in (getattr(args, 'wait_for', None) or [])]
        if extra:
            replay += ['-p', f'graph_wait_extra:=[{",".join(extra)}]']
        # A recorded run holds /analysis/* and /flight/*: our own nodes publish them afresh.
        groups = (('analysis', topics.ANALYSIS_TOPICS), ('flight', topics.FLIGHT_TOPICS))
        ours = [t.name for name, group in groups if any(sp.name == name for sp in specs)
                for t in group if t.name in in_bag]
        if ours:
            notes.append(f'replay: {", ".join(ours)} of the bag not played (the graph publishes them)')
            replay += ['-p', f'exclude_topics:=[{",".join(ours)}]']
        replay += stats('replay')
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
    p.add_argument('--pressure-unit', choices=('Pa', 'kPa', 'MPa', 'bar', 'psi'),
                   help='unit of a numeric (std_msgs) pressure topic of the bag (default Pa; '
                   'FluidPressure is Pa)')
    p.add_argument('--no-plausibility', action='store_true',
                   help='play such a topic even if its values are implausible for the unit')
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
    p.add_argument('--stop-when-done', action='store_true',
                   help='stop the graph (and print the accounting) once the replay has finished and the '
                   'analysis and flight nodes are done (default: keep running until Ctrl-C)')
    p.add_argument('--wait-for', metavar='TOPIC[=N]', action='append', type=_wait_for,
                   help='do not start playing before N (default 1) more subscribers, outside the graph, '
                   'are matched on TOPIC (repeatable)')
    p.add_argument('--source', metavar='URL', help='live DAQ source instead of a bag: tcp://HOST:PORT, '
                   'udp://HOST:PORT or a growing CSV/TSV/TDMS file (srm acquire, docs/acquisition.md)')
    return p


def _demo_parser() -> argparse.ArgumentParser:
    """The ``srm demo`` parser: the graph options with demo defaults, plus ``--grace``/``--no-report``."""
    p = argparse.ArgumentParser(prog='srm demo', description=demo_main.__doc__)
    _graph_options(p)
    p.set_defaults(bag=DEFAULT_BAG, rate=1.0, no_replay=False)
    p.add_argument('--grace', type=float, default=DONE_TIMEOUT,
                   help='after the replay, wait at most this long for the analysis and flight nodes to be '
                   f'done, s (default {DONE_TIMEOUT:g}; the graph stops as soon as they are)')
    p.add_argument('--no-report', action='store_true', help='do not write the HTML run report at the end')
    for action in p._actions:  # the demo's own defaults in its help
        if action.dest == 'bag':
            action.help = f'shipped bag name or path (default {DEFAULT_BAG})'
        elif action.dest == 'rate':
            action.help = 'replay rate factor (default 1.0 = live pace; 0 = as fast as possible)'
    return p


def _wait_for(text: str) -> tuple[str, int]:
    """``--wait-for TOPIC[=N]`` -> (topic, N)."""
    topic, _, n = text.partition('=')
    try:
        count = int(n) if n else 1
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: expected TOPIC or TOPIC=N') from None
    if not topic or count < 1:
        raise argparse.ArgumentTypeError(f'{text!r}: expected TOPIC or TOPIC=N with N >= 1')
    return topic, count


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


class _StopSignals:
    """SIGINT, SIGTERM and SIGHUP set one flag, from the first line of ``srm run``/``srm demo`` on.

    Installed explicitly (also over an inherited SIG_IGN, e.g. a launcher started in the
    background by a script), so a signal during start-up is never lost, and never a traceback.
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum = 0
        self._previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
        if stop_signals.received:  # arrived while the launcher was imported (srm_stand.cli)
            self._on_signal(stop_signals.received[0], None)

    def _on_signal(self, signum: int, _frame: object) -> None:
        self.signum = self.signum or signum
        self.event.set()

    def is_set(self) -> bool:
        return self.event.is_set()

    @property
    def name(self) -> str:
        return 'Ctrl-C' if self.signum == signal.SIGINT else signal.Signals(self.signum).name

    def restore(self) -> None:
        for s, h in self._previous.items():
            signal.signal(s, h)


def _stats_final(stats_dir: Path | None, name: str) -> bool:
    """True once node ``name`` has written its final statistics (everything it published acknowledged)."""
    if stats_dir is None:
        return False
    try:
        return bool(json.loads((stats_dir / f'{name}.json').read_text()).get('final'))
    except (OSError, ValueError):
        return False


def _workers_done(graph: Graph, stats_dir: Path | None) -> bool:
    """True when every analysis/flight node of the graph has said it is done (its statistics)."""
    if stats_dir is None:
        return False
    for name in WORKERS:
        if name not in graph.procs or graph.procs[name].poll() is not None:
            continue
        try:
            if not json.loads((stats_dir / f'{name}.json').read_text()).get('done'):
                return False
        except (OSError, ValueError):
            return False
    return True


def _run_graph(graph: Graph, stop: _StopSignals, *, stop_after_replay: float | None,
               stats_dir: Path | None = None) -> int:
    """Supervise until a stop signal, a node dying, or the replay finishing; returns the exit code.

    With ``stop_after_replay`` (srm demo, srm run --stop-when-done) the graph is stopped
    once the replay has finished and the analysis and flight nodes are done, or at most
    ``stop_after_replay`` s later.
    """
    rc = 0
    try:
        graph.start(stop.event)
        replay_done = None
        while not stop.is_set():
            time.sleep(0.02)
            exited = graph.poll()
            if 'replay' in exited and replay_done is None and exited['replay'] == 0:
                replay_done = time.monotonic()
                graph.expected_exit.add('replay')
                graph.say('replay finished' + ('' if stop_after_replay is not None else
                                               '; the other nodes keep running (Ctrl-C to stop)'))
            dead = {n: c for n, c in exited.items() if n not in graph.expected_exit}
            if dead:
                for n, c in dead.items():
                    why = ' (its module does not import)' if c == IMPORT_FAILED else ''
                    graph.say(f'{n} exited unexpectedly with code {c}{why}; stopping the graph')
                rc = 1
                break
            if replay_done is not None and stop_after_replay is not None:
                if _workers_done(graph, stats_dir):
                    break
                if time.monotonic() - replay_done >= stop_after_replay:
                    graph.say(f'the nodes are not done {stop_after_replay:g} s after the replay; '
                              'stopping them')
                    break
            if replay_done is not None and len(exited) == len(graph.procs):
                break
        if stop.is_set():
            graph.say(f'{stop.name}: stopping the nodes (recorder last)')
    finally:
        # a second signal only sets the flag again: the stop completes
        codes = graph.stop(finished=lambda name: _stats_final(stats_dir, name))
        graph.join_output()
    bad = {n: c for n, c in codes.items() if c not in (0, -signal.SIGINT, 130) and n in graph.expected_exit
           and c != -signal.SIGTERM}
    for n, c in bad.items():
        graph.say(f'{n} exited with code {c} while stopping')
    return rc or (1 if bad else 0)


#: consumed counts compared with the published ones (the status and firing readers keep the last only)
_NOT_ACCOUNTED_CONSUMED = (topics.STAND_FIRING.name, topics.REPLAY_STATUS.name)


def _accounting(graph: Graph, stats_dir: Path, record: Path | None, prog: str,
                info: dict[str, object]) -> int:
    """Print the per-topic table (published, recorded, consumed); 1 if anything was lost.

    The counts go to ``run_stats.json`` in the run directory when there is one.
    """
    from srm_stand.bag_io import open_reader

    nodes: dict[str, dict] = {}
    problems: list[str] = []
    for name in graph.procs:
        if name == 'foxglove':
            continue
        path = stats_dir / f'{name}.json'
        try:
            nodes[name] = json.loads(path.read_text())
        except (OSError, ValueError):
            problems.append(f'{name}: no statistics (the node did not start or did not stop cleanly)')
    recorded: dict[str, int] | None = None
    if record is not None:
        try:
            reader = open_reader(record)
            try:
                recorded = {c.topic: c.msgcount for c in reader.connections}
            finally:
                reader.close()
        except Exception as exc:
            problems.append(f'{record}: recording not readable ({exc})'.splitlines()[0])
            recorded = {}
    published = {n: d.get('published', {}) for n, d in nodes.items()}
    consumed = {n: {t: c for t, c in d.get('consumed', {}).items() if t not in _NOT_ACCOUNTED_CONSUMED}
                for n, d in nodes.items() if n in WORKERS}
    rows = account(published, recorded, consumed)
    for row in rows:
        problems.extend(row.problems)
    for n, d in nodes.items():
        problems.extend(f'{n}: {p}' for p in d.get('problems', []))
    for line in format_table(rows):
        graph.say(line)
    results = {n: d.get('results', {}) for n, d in nodes.items() if d.get('results')}
    data = {**info, 'ok': not problems, 'problems': problems, 'results': results, 'nodes': nodes,
            'topics': [{'topic': r.topic, 'published': r.published, 'recorded': r.recorded,
                        'consumed': r.consumed, 'lost': r.problems} for r in rows]}
    if record is not None and record.is_dir():
        (record / 'run_stats.json').write_text(json.dumps(data, indent=1, default=str))
    for p in problems:
        print(f'{prog}: error: {p}', file=sys.stderr, flush=True)
    return 1 if problems else 0


def _check_graph_remaps(forwarded: Sequence[str], bag: str | None) -> tuple[list[str], list[str]]:
    """Errors and warnings of the forwarded ``-r`` topic remaps (before anything starts)."""
    remaps = parse_remaps_args(forwarded)
    if not remaps:
        return [], []
    known = {t.name: t.type for t in topics.TOPICS.values()}
    if bag is not None:
        known.update(bag_topics(bag))
    return check_remaps(remaps, known)


def main(argv: Sequence[str] | None = None) -> int:
    """``srm run``: start replay, analysis, flight and recorder nodes; Ctrl-C stops them."""
    stop = _StopSignals()  # first: a signal during start-up is honoured
    try:
        return _run_main(argv, stop)
    finally:
        stop.restore()


def _run_main(argv: Sequence[str] | None, stop: _StopSignals) -> int:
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
    remap_errors, remap_warnings = _check_graph_remaps(forwarded, args.bag)
    if remap_errors:
        parser.exit(2, f'srm run: error: {remap_errors[0]}\n')
    record = None
    if not args.no_record:
        name = Path(args.bag).name if args.bag else 'live'
        record = Path(args.record) if args.record else _root() / 'runs' / f'{_stamp()}_{name}'
        record = record.resolve()
        record.parent.mkdir(parents=True, exist_ok=True)
    notes: list[str] = [f'warning: {w}' for w in remap_warnings]
    stats_dir = Path(tempfile.mkdtemp(prefix='srm-graph-'))
    try:
        specs = _build(args, record, notes, stats_dir)
    except KeyboardInterrupt:
        stop.event.set()
    if stop.is_set():  # a signal while checking the node modules: nothing started yet
        print('srm run: interrupted before any node started', file=sys.stderr)
        shutil.rmtree(stats_dir, ignore_errors=True)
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
    try:
        rc = _run_graph(graph, stop, stop_after_replay=DONE_TIMEOUT if args.stop_when_done else None,
                        stats_dir=stats_dir)
        info = {'command': 'srm run', 'bag': args.bag, 'rate': args.rate, 'record': str(record or '')}
        return rc or _accounting(graph, stats_dir, record, 'srm run', info)
    finally:
        shutil.rmtree(stats_dir, ignore_errors=True)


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
    stop = _StopSignals()  # first: a signal during start-up is honoured
    try:
        return _demo_main(argv, stop)
    finally:
        stop.restore()


def _demo_main(argv: Sequence[str] | None, stop: _StopSignals) -> int:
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
    stats_dir = Path(tempfile.mkdtemp(prefix='srm-graph-'))
    try:
        specs = _build(args, run_dir, notes, stats_dir)
    except KeyboardInterrupt:
        stop.event.set()
    if stop.is_set():  # a signal while checking the node modules: nothing started yet
        print('srm demo: interrupted before any node started', file=sys.stderr)
        shutil.rmtree(stats_dir, ignore_errors=True)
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
    try:
        rc = _run_graph(graph, stop, stop_after_replay=args.grace, stats_dir=stats_dir)
        if not (run_dir / 'metadata.yaml').exists():
            print(f'srm demo: no recording in {run_dir}', file=sys.stderr)
            return rc or 1
        info = {'command': 'srm demo', 'bag': args.bag, 'rate': args.rate, 'record': str(run_dir)}
        rc = _accounting(graph, stats_dir, run_dir, 'srm demo', info) or rc
    finally:
        shutil.rmtree(stats_dir, ignore_errors=True)
    print(run_dir)
    print(f'recorded: {_summary(run_dir)}')
    if not args.no_report:
        from srm_analysis.report import make_report

        page = make_report(run_dir, run_dir.parent / f'{run_dir.name}_report')
        print(f'report: {page}')
    return rc
