"""The ``srm`` command: one entry point for every offline tool and the launcher.

Each sub-command lives in the package that owns it and is imported only when used, so
``srm response`` does not pay for rclpy and ``srm fly`` does not need the analysis code.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

__all__ = ['COMMANDS', 'main']

#: sub-command -> (``module:function`` taking argv, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    'demo': ('srm_stand.launcher:demo_main',
             'replay a shipped firing through the whole node graph into an MCAP run'),
    'run': ('srm_stand.launcher:main', 'start the node graph (replay, analysis, flight, recorder)'),
    'generate': ('srm_stand.synthetic_cli:main', 'generate synthetic SPRM-01 firings as bags'),
    'import': ('srm_stand.daq_import:main', 'convert CSV/TSV, TDMS or bags into a canonical bag'),
    'play': ('srm_stand.replay_node:main', 'run the replay node alone'),
    'record': ('srm_stand.integrity:record_main', 'run the recorder node alone; --recover repairs bags'),
    'info': ('srm_stand.bag_io:info_main', 'print the topics, types and counts of a bag'),
    'verify': ('srm_stand.integrity:verify_main', 'check every chunk, CRC and message of bags (0 = intact)'),
    'analyze': ('srm_analysis.cli:analyze_main', 'instability analysis of bags, offline'),
    'response': ('srm_analysis.response_cli:main', 'QSHOD pressure-coupled response'),
    'fly': ('srm_flight.cli:main', 'pitch-plane trajectory from a thrust source'),
    'bridge': ('srm_stand.foxglove_bridge_node:main', 'serve the live topics to the Foxglove app'),
    'discovery-server': ('srm_stand.network:discovery_server_main',
                         'Fast DDS discovery server for --network lab (docs/network.md)'),
    'security': ('srm_stand.security:main', 'DDS Security keystore and enclaves (docs/network.md)'),
    'report': ('srm_analysis.report:main', 'HTML report (figures, CSV) of recorded runs or bags'),
    'acquire': ('srm_stand.acquire_node:main', 'live DAQ stream onto the stand topics; arm, trigger, '
                'record each firing'),
    'daq-sim': ('srm_stand.daq.sim:main',
                'stream a bag or scenario to srm acquire at live pace (a stand-in DAQ)'),
    'campaign': ('srm_analysis.campaign:main', 'compare many firings: table, temperature sensitivity, page'),
}


def _usage() -> str:
    width = max(len(name) for name in COMMANDS)
    lines = ['usage: srm COMMAND [ARGS ...]', '', 'commands:']
    lines += [f'  {name:<{width}}  {help_}' for name, (_, help_) in COMMANDS.items()]
    lines += ['', "Run 'srm COMMAND --help' for the options of one command."]
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch ``srm COMMAND ...`` to the command's ``main(argv)``; returns its exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ('-h', '--help'):
        print(_usage())
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        print(f'srm: unknown command {name!r}\n\n{_usage()}', file=sys.stderr)
        return 2
    module_name, func_name = COMMANDS[name][0].split(':')
    if name in ('run', 'demo'):  # a stop signal while the launcher imports is honoured (issue 9)
        importlib.import_module('srm_stand.stop_signals').catch_early()
    func = getattr(importlib.import_module(module_name), func_name)
    result = func(rest)
    return int(result or 0)


if __name__ == '__main__':
    sys.exit(main())
