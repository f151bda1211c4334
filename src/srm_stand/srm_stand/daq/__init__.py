"""Live acquisition from a lab's DAQ, without ROS: wire format, sender, receivers, trigger.

* :mod:`srm_stand.daq.protocol` — the srm-daq binary framing (docs/daq-protocol.md).
* :mod:`srm_stand.daq.sender` — :class:`DaqSender`, what lab code calls with numpy arrays.
* :mod:`srm_stand.daq.receiver` — TCP server and UDP receiver into a bounded queue.
* :mod:`srm_stand.daq.session` — sessions, records, gap accounting, re-blocking.
* :mod:`srm_stand.daq.follow` — following a growing CSV/TSV or TDMS file.
* :mod:`srm_stand.daq.trigger` — arm/trigger with a pre-trigger ring buffer, one bag per firing.
* :mod:`srm_stand.daq.acquisition` — the loop the acquisition node runs.

Nothing here imports rclpy; ``srm acquire`` (:mod:`srm_stand.acquire_node`) is the thin node.
"""

from srm_stand.daq.protocol import ChannelSpec
from srm_stand.daq.sender import DaqSender, parse_url

__all__ = ['ChannelSpec', 'DaqSender', 'parse_url']
