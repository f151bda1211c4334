"""Where the nodes' DDS traffic may go: this host only (default) or the lab network.

Two network modes, chosen by the launcher's ``--network`` or, for nodes started one by one,
by the ``SRM_NETWORK`` environment variable (docs/network.md):

``local`` (default)
    Every participant loads ``config/fastdds_local.xml``: shared memory plus a UDPv4
    transport allowed on 127.0.0.1 only, unicast discovery on loopback, no multicast. Every
    socket a node opens is bound to 127.0.0.1. ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is set to
    ``SYSTEM_DEFAULT`` so that rmw keeps that configuration (its ``LOCALHOST`` range adds a
    UDP transport of its own that binds every interface).
``lab``
    Discovery through a Fast DDS discovery server (``SRM_DISCOVERY_SERVER=HOST:PORT``, which
    becomes ``ROS_DISCOVERY_SERVER`` with ``ROS_SUPER_CLIENT=TRUE`` so that the recorder and
    the Foxglove bridge see the whole graph), no multicast; UDP only on the interface that
    reaches the server (or ``SRM_NETWORK_INTERFACE``), plus shared memory between the nodes
    of one host. The profile is written to a cache file of its own.

:func:`configure_environment` turns those settings into the variables Fast DDS and rmw read;
every node calls it (:func:`configure_process`, from ``run_node``) before ``rclpy.init``; the
launcher gives its result to the child processes. This module does not import rclpy.
"""

from __future__ import annotations

import contextlib
import hashlib
import ipaddress
import os
import socket
import struct
import sys
import tempfile
from collections.abc import Mapping, MutableMapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from srm_stand.errors import NetworkError, SecurityError, SrmStandError

__all__ = [
    'DEFAULT_DISCOVERY_PORT',
    'ENV_DISCOVERY_SERVER',
    'ENV_INTERFACE',
    'ENV_NETWORK',
    'ENV_SECURITY',
    'LOCAL_PROFILE_NAME',
    'MODES',
    'NetworkConfig',
    'SocketEntry',
    'add_launcher_options',
    'adopt_ros_security',
    'check_discovery_server',
    'config_from_env',
    'configure_environment',
    'configure_process',
    'discovery_server_main',
    'find_discovery_server',
    'graph_environment',
    'interface_towards',
    'lab_profile_xml',
    'local_profile_path',
    'parse_discovery_server',
    'process_sockets',
]

#: Network modes.
MODES = ('local', 'lab')
#: Environment variables read for nodes started one by one (the launcher sets them too).
ENV_NETWORK = 'SRM_NETWORK'
ENV_DISCOVERY_SERVER = 'SRM_DISCOVERY_SERVER'
ENV_INTERFACE = 'SRM_NETWORK_INTERFACE'
ENV_SECURITY = 'SRM_SECURITY'
ENV_TLS = 'SRM_TLS'
ENV_ENCLAVE = 'SRM_ENCLAVE'
#: enclave of the discovery server in a --tls keystore
SERVER_ENCLAVE = '/srm/discovery_server'
#: GUID prefix of discovery server 0 (what ROS_DISCOVERY_SERVER's first entry means)
_SERVER_PREFIX = '44.53.00.5f.45.50.52.4f.53.49.4d.41'
#: set once the discovery server answered, so that the launcher's children do not probe again
_PROBED_ENV = 'SRM_DISCOVERY_SERVER_CHECKED'
#: Fast DDS's default discovery server port (``fast-discovery-server -p``).
DEFAULT_DISCOVERY_PORT = 11811
LOCAL_PROFILE_NAME = 'fastdds_local.xml'
_PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'  # the name Fast DDS 2.14 reads (not FASTDDS_...)
_LAB_PROFILE_PREFIX = 'fastdds_lab_'
#: The replay's writer timing, kept in every profile we write (see fastdds_local.xml).
_WRITER_PROFILE = """  <data_writer profile_name="srm_replay_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>5000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
"""


@dataclass(frozen=True)
class NetworkConfig:
    """Network settings of one node or graph.

    Attributes
    ----------
    mode : str
        ``'local'`` or ``'lab'``.
    discovery_server : tuple of (str, int) or None
        Discovery server address (IPv4 literal, port); required in lab mode.
    interface : str or None
        IPv4 address of this host's interface on the lab network; None = the one that
        routes to the discovery server.
    tls : Path or None
        Keystore (``srm security create-keystore``) for mutual TLS between the hosts: TCP
        instead of UDP, every participant presents its enclave's certificate and accepts
        only peers whose certificate the keystore's identity CA issued (lab mode only).
    enclave : str or None
        Enclave of this process in the keystore (``/srm/<node>``), required with ``tls``.
    """

    mode: str = 'local'
    discovery_server: tuple[str, int] | None = None
    interface: str | None = None
    tls: Path | None = None
    enclave: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise NetworkError(f'network mode {self.mode!r}: expected one of {", ".join(MODES)}')
        if self.mode == 'lab' and self.discovery_server is None:
            raise NetworkError(f'network mode lab needs a discovery server (--discovery-server HOST:PORT '
                               f'or {ENV_DISCOVERY_SERVER})')
        if self.mode == 'local' and self.discovery_server is not None:
            raise NetworkError('--discovery-server is only used with --network lab')
        if self.tls is not None and self.mode != 'lab':
            raise NetworkError('--tls is only used with --network lab')
        if self.tls is not None and not self.enclave:
            raise NetworkError(f'--tls {self.tls}: no enclave for this node (set {ENV_ENCLAVE}=/srm/<node>; '
                               'srm run sets it per node)')


def _ipv4(text: str, what: str) -> str:
    try:
        return str(ipaddress.IPv4Address(text))
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(text, None, socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError):
        raise NetworkError(f'{what} {text!r}: not an IPv4 address or a known host name') from None
    return str(infos[0][4][0])


def parse_discovery_server(text: str) -> tuple[str, int]:
    """``HOST[:PORT]`` -> (IPv4 address, port); host names are resolved once, here.

    Raises
    ------
    NetworkError
        Empty, malformed, a port outside 1..65535, or a host that does not resolve.
    """
    what = 'discovery server'
    text = text.strip()
    if not text or ';' in text:
        raise NetworkError(f'{what} {text!r}: expected HOST:PORT (one server)')
    host, sep, port_text = text.rpartition(':')
    if not sep:
        host, port_text = text, str(DEFAULT_DISCOVERY_PORT)
    try:
        port = int(port_text)
    except ValueError:
        raise NetworkError(f'{what} {text!r}: port {port_text!r} is not a number') from None
    if not 1 <= port <= 65535:
        raise NetworkError(f'{what} {text!r}: port {port} outside 1..65535')
    if not host:
        raise NetworkError(f'{what} {text!r}: no host')
    return _ipv4(host, what), port


def interface_towards(address: str) -> str:
    """This host's IPv4 address that routes to ``address`` (a UDP connect: nothing is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.connect((address, DEFAULT_DISCOVERY_PORT))
        except OSError as exc:
            raise NetworkError(f'discovery server {address}: no route from this host '
                               f'({exc.strerror})') from None
        return str(sock.getsockname()[0])


def _rtps_param(pid: int, value: bytes) -> bytes:
    value += b'\0' * (-len(value) % 4)
    return struct.pack('<HH', pid, len(value)) + value


def _rtps_locator(ip: str, port: int) -> bytes:
    return struct.pack('<iI', 1, port) + b'\0' * 12 + socket.inet_aton(ip)  # LOCATOR_KIND_UDPv4


def _participant_announcement(prefix: bytes, ip: str, port: int, lease_s: int) -> bytes:
    """An RTPS message with one SPDP DATA(p): a participant with a metatraffic locator ip:port.

    RTPS 2.2 (OMG formal/14-09-01) sec. 8.3 and 9.4/9.6; Fast DDS's discovery server also
    needs the writer's sample identity as inline QoS (PID_RELATED_SAMPLE_IDENTITY and its
    vendor-specific twin 0x800f) to accept a participant it has not seen.
    """
    writer = b'\x00\x01\x00\xc2'  # ENTITYID_SPDP_BUILTIN_RTPS_PARTICIPANT_WRITER
    reader = b'\x00\x01\x00\xc7'  # ENTITYID_SPDP_BUILTIN_RTPS_PARTICIPANT_READER
    sn = struct.pack('<iI', 0, 1)
    identity = prefix + writer + sn
    inline = _rtps_param(0x0083, identity) + _rtps_param(0x800F, identity) + _rtps_param(0x0001, b'')
    params = [
        _rtps_param(0x0015, bytes([2, 2])),                    # PID_PROTOCOL_VERSION
        _rtps_param(0x0016, b'\x01\x0f'),                      # PID_VENDORID (eProsima)
        _rtps_param(0x0050, prefix + b'\x00\x00\x01\xc1'),     # PID_PARTICIPANT_GUID
        _rtps_param(0x0032, _rtps_locator(ip, port)),           # PID_METATRAFFIC_UNICAST_LOCATOR
        _rtps_param(0x0031, _rtps_locator(ip, port)),           # PID_DEFAULT_UNICAST_LOCATOR
        _rtps_param(0x0002, struct.pack('<iI', lease_s, 0)),    # PID_PARTICIPANT_LEASE_DURATION
        _rtps_param(0x0058, struct.pack('<I', 0x3)),            # PID_BUILTIN_ENDPOINT_SET: SPDP only
        _rtps_param(0x0001, b''),                               # PID_SENTINEL
    ]
    payload = b'\x00\x03\x00\x00' + b''.join(params)           # PL_CDR_LE
    body = struct.pack('<HH', 0, 16) + reader + writer + sn + inline + payload
    header = b'RTPS' + bytes([2, 2]) + b'\x01\x0f' + prefix
    return header + struct.pack('<BBH', 0x15, 0x07, len(body)) + body  # DATA, flags E|Q|D


def check_discovery_server(host: str, port: int, timeout: float = 2.0) -> float:
    """Check that a Fast DDS discovery server answers on ``host:port``; returns the reply time, s.

    Announces a short-lived participant (2 s lease, no endpoints) with one SPDP DATA(p) to
    the server, as a client's first message does, and waits for any RTPS reply on the
    locator it announced. ICMP "port unreachable" (nothing listens there) is reported at once.

    Raises
    ------
    NetworkError
        No route, nothing listening, or no RTPS reply within ``timeout`` s.
    """
    import errno
    import time

    where = f'discovery server {host}:{port}'
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect((host, port))
        except OSError as exc:
            raise NetworkError(f'{where}: unreachable from this host ({exc.strerror})') from None
        local_ip = probe.getsockname()[0]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind((local_ip, 0))
            sock.settimeout(0.1)
            prefix = b'\x01\x0f' + os.urandom(10)
            message = _participant_announcement(prefix, local_ip, sock.getsockname()[1], 2)
            t0 = time.monotonic()
            next_send = t0
            while time.monotonic() - t0 < timeout:
                if time.monotonic() >= next_send:
                    try:
                        probe.send(message)  # connected: ICMP errors come back on this socket
                    except OSError as exc:
                        if exc.errno == errno.ECONNREFUSED:
                            raise NetworkError(f'{where}: nothing listens there (start it with srm '
                                               f'discovery-server --listen {host} --port {port})') from None
                        raise NetworkError(f'{where}: unreachable ({exc.strerror})') from None
                    next_send = time.monotonic() + 0.25
                try:
                    data = sock.recv(65536)
                except TimeoutError:
                    continue
                if data[:4] == b'RTPS':
                    return time.monotonic() - t0
    raise NetworkError(f'{where}: no answer within {timeout:g} s (not running, wrong address, or a '
                       f'firewall between; UDP {port} must be open)')


def config_from_env(env: Mapping[str, str]) -> NetworkConfig:
    """The :class:`NetworkConfig` the ``SRM_NETWORK*`` variables describe (local if unset)."""
    mode = env.get(ENV_NETWORK, '').strip() or 'local'
    server_text = env.get(ENV_DISCOVERY_SERVER, '').strip()
    server = parse_discovery_server(server_text) if server_text else None
    iface = env.get(ENV_INTERFACE, '').strip() or None
    if iface is not None:
        iface = _ipv4(iface, ENV_INTERFACE)
    if mode == 'local' and server is not None:
        raise NetworkError(f'{ENV_DISCOVERY_SERVER} is set but {ENV_NETWORK} is not lab')
    tls_text = env.get(ENV_TLS, '').strip()
    tls = Path(tls_text).expanduser().resolve() if tls_text else None
    return NetworkConfig(mode=mode, discovery_server=server, interface=iface, tls=tls,
                         enclave=env.get(ENV_ENCLAVE, '').strip() or None)


def _config_dirs() -> list[Path]:
    dirs = [Path(__file__).resolve().parents[1] / 'config']
    try:  # an installed (non-symlink) package: share/srm_stand/config
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory('srm_stand')) / 'config')
    except (ImportError, LookupError, KeyError, ValueError):
        pass
    return dirs


def local_profile_path() -> Path:
    """The shipped loopback-only Fast DDS profile (``config/fastdds_local.xml``)."""
    from xml.etree import ElementTree

    for folder in _config_dirs():
        path = folder / LOCAL_PROFILE_NAME
        if path.is_file():
            # Fast DDS falls back to its defaults (every interface, multicast) when a profile
            # does not parse, with only a log line: refuse a broken profile instead.
            try:
                ElementTree.parse(path)
            except ElementTree.ParseError as exc:
                raise NetworkError(f'{path}: not valid XML ({exc}); Fast DDS would ignore it') from None
            return path
    raise NetworkError(f'{LOCAL_PROFILE_NAME} not found in {", ".join(str(d) for d in _config_dirs())}')


def _profile_cache() -> Path:
    base = os.environ.get('XDG_RUNTIME_DIR') or tempfile.gettempdir()
    folder = Path(base) / f'srm-stand-fastdds-{os.getuid()}'
    folder.mkdir(mode=0o700, exist_ok=True)
    return folder


def _is_ours(path: str) -> bool:
    """Whether a profiles file is one srm-stand ships or writes (so a mode change may replace it)."""
    if not path:
        return True
    p = Path(path)
    name = p.name
    return name in (LOCAL_PROFILE_NAME, 'fastdds_replay.xml') or name.startswith(_LAB_PROFILE_PREFIX)


def _profile_head(comment: str) -> str:
    """XML prolog, ``comment`` and the shared-memory transport that both lab profiles open with."""
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- {comment} -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>srm_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
"""


def lab_profile_xml(interface: str) -> str:
    """Fast DDS profile of the lab mode: shared memory + UDPv4 on ``interface`` only."""
    iface = str(ipaddress.IPv4Address(interface))
    head = _profile_head(
        'Written by srm_stand.network for the lab-network mode (docs/network.md): shared memory\n'
        f'     between the nodes of this host, UDPv4 on {iface} only. Discovery goes through the\n'
        '     discovery server (ROS_DISCOVERY_SERVER, ROS_SUPER_CLIENT): no multicast.')
    return head + f"""    <transport_descriptor>
      <transport_id>srm_udp_lab</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>{iface}</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="srm_lab_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>srm_shm</transport_id>
        <transport_id>srm_udp_lab</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
{_WRITER_PROFILE}</profiles>
"""


def _write_lab_profile(interface: str) -> Path:
    return _write_profile(lab_profile_xml(interface))


def _tls_block(keystore: Path, enclave: str) -> str:
    folder = keystore / 'enclaves' / enclave.lstrip('/')
    return f"""      <tls>
        <private_key_file>{folder / 'key.pem'}</private_key_file>
        <cert_chain_file>{folder / 'cert.pem'}</cert_chain_file>
        <verify_file>{folder / 'identity_ca.cert.pem'}</verify_file>
        <verify_mode><verify>VERIFY_PEER</verify><verify>VERIFY_FAIL_IF_NO_PEER_CERT</verify></verify_mode>
        <options><option>DEFAULT_WORKAROUNDS</option><option>NO_SSLV2</option><option>NO_SSLV3</option>
          <option>NO_COMPRESSION</option></options>
      </tls>
"""


def tls_profile_xml(interface: str, server: tuple[str, int], keystore: Path, enclave: str, *,
                    server_side: bool = False) -> str:
    """Fast DDS profile of the lab mode with mutual TLS (TCPv4 + TLS, shared memory on the host).

    ``server_side``: the discovery server itself (SERVER, listening on ``server``); else a
    SUPER_CLIENT of it, listening on a port the system assigns.
    """
    iface = str(ipaddress.IPv4Address(interface))
    host, port = server
    listen = port if server_side else 0
    if server_side:
        rtps = f"""      <prefix>{_SERVER_PREFIX}</prefix>
      <userTransports><transport_id>srm_tls</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config><discoveryProtocol>SERVER</discoveryProtocol></discovery_config>
        <metatrafficUnicastLocatorList>
          <locator><tcpv4><physical_port>{port}</physical_port><address>{host}</address></tcpv4></locator>
        </metatrafficUnicastLocatorList>
      </builtin>"""
    else:
        rtps = f"""      <userTransports>
        <transport_id>srm_shm</transport_id>
        <transport_id>srm_tls</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <discoveryProtocol>SUPER_CLIENT</discoveryProtocol>
          <discoveryServersList>
            <RemoteServer prefix="{_SERVER_PREFIX}">
              <metatrafficUnicastLocatorList>
                <locator><tcpv4><physical_port>{port}</physical_port><address>{host}</address></tcpv4></locator>
              </metatrafficUnicastLocatorList>
            </RemoteServer>
          </discoveryServersList>
        </discovery_config>
      </builtin>"""
    head = _profile_head(
        'Written by srm_stand.network for the lab-network mode with mutual TLS (docs/network.md):\n'
        f'     TCPv4 + TLS on {iface} only, certificate of enclave {enclave}; peers must present a\n'
        '     certificate of the same identity CA. Shared memory between the nodes of this host.')
    return head + f"""    <transport_descriptor>
      <transport_id>srm_tls</transport_id>
      <type>TCPv4</type>
      <listening_ports><port>{listen}</port></listening_ports>
      <interfaceWhiteList><address>{iface}</address></interfaceWhiteList>
{_tls_block(keystore, enclave)}    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="srm_lab_tls_participant" is_default_profile="true">
    <rtps>
{rtps}
    </rtps>
  </participant>
{_WRITER_PROFILE}</profiles>
"""


def _write_profile(text: str) -> Path:
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = _profile_cache() / f'{_LAB_PROFILE_PREFIX}{digest}.xml'
    if not path.is_file():
        tmp = path.with_suffix(f'.{os.getpid()}.tmp')
        tmp.write_text(text)
        os.replace(tmp, path)  # atomic: concurrent nodes write the same content
    return path


def check_discovery_server_tls(host: str, port: int, keystore: Path, enclave: str,
                               timeout: float = 3.0) -> None:
    """TLS handshake with the discovery server, presenting ``enclave``'s certificate.

    Checks that the server listens, that its certificate comes from the keystore's identity
    CA, and that it accepts ours (it requires one). Raises :class:`NetworkError` otherwise.
    """
    import ssl

    folder = keystore / 'enclaves' / enclave.lstrip('/')
    where = f'discovery server {host}:{port} (TLS)'
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ctx.check_hostname = False  # Fast DDS checks the chain, not host names
    ctx.verify_mode = ssl.CERT_REQUIRED
    try:
        ctx.load_cert_chain(folder / 'cert.pem', folder / 'key.pem')
        ctx.load_verify_locations(folder / 'identity_ca.cert.pem')
    except (OSError, ssl.SSLError) as exc:
        raise NetworkError(f'{folder}: cannot load the TLS certificate ({exc})') from None
    try:
        with socket.create_connection((host, port), timeout=timeout) as raw, \
                ctx.wrap_socket(raw, server_hostname=host) as tls:
            tls.settimeout(0.5)
            with contextlib.suppress(TimeoutError):  # TLS 1.3: a refusal of our certificate
                tls.recv(1)                           # arrives with the first read
    except ConnectionRefusedError:
        raise NetworkError(f'{where}: nothing listens there (start it with srm discovery-server '
                           f'--listen {host} --port {port} --tls {keystore})') from None
    except ssl.SSLCertVerificationError as exc:
        raise NetworkError(f'{where}: its certificate is not from the identity CA of {keystore} '
                           f'({exc.verify_message})') from None
    except ssl.SSLError as exc:
        raise NetworkError(f'{where}: TLS handshake refused ({exc.reason}): is it started with '
                           f'--tls {keystore}?') from None
    except TimeoutError:
        raise NetworkError(f'{where}: no answer within {timeout:g} s') from None
    except OSError as exc:
        raise NetworkError(f'{where}: unreachable ({exc.strerror})') from None


def configure_environment(config: NetworkConfig, env: MutableMapping[str, str]) -> MutableMapping[str, str]:
    """Set the Fast DDS / rmw variables of ``config`` in ``env`` (returned too).

    A ``FASTRTPS_DEFAULT_PROFILES_FILE`` the user pointed at a profile of their own is kept
    in local mode (they chose their transports); the lab mode always uses its own profile.

    Raises
    ------
    NetworkError
        No route to the discovery server, or the shipped profile is missing.
    """
    env[ENV_NETWORK] = config.mode
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return env
    for name in ('ROS_DISCOVERY_SERVER', 'ROS_SUPER_CLIENT', 'ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS'):
        env.pop(name, None)
    if config.mode == 'local':
        env.pop(ENV_DISCOVERY_SERVER, None)
        current = env.get(_PROFILE_ENV, '')
        if _is_ours(current):
            env[_PROFILE_ENV] = str(local_profile_path())
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
        elif env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '') in ('', 'SYSTEM_DEFAULT'):
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        return env
    assert config.discovery_server is not None
    host, port = config.discovery_server
    iface = config.interface or interface_towards(host)
    env[ENV_DISCOVERY_SERVER] = f'{host}:{port}'
    if config.interface:
        env[ENV_INTERFACE] = config.interface
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
    if config.tls is not None:
        assert config.enclave is not None
        env[ENV_TLS] = str(config.tls)
        env[ENV_ENCLAVE] = config.enclave
        text = tls_profile_xml(iface, (host, port), config.tls, config.enclave)
        env[_PROFILE_ENV] = str(_write_profile(text))
        return env  # discovery server and SUPER_CLIENT role are in the profile
    env[_PROFILE_ENV] = str(_write_lab_profile(iface))
    env['ROS_DISCOVERY_SERVER'] = f'{host}:{port}'
    env['ROS_SUPER_CLIENT'] = 'TRUE'
    return env


def configure_process(env: MutableMapping[str, str] | None = None) -> NetworkConfig:
    """Configure this process's DDS from ``SRM_NETWORK*`` (and ``SRM_SECURITY``) before ``rclpy.init``.

    Every node calls this first (:func:`srm_stand.base_node.run_node`); the launcher calls it
    for its children. In lab mode the discovery server is probed first (:func:`check_discovery_server`).

    Raises
    ------
    NetworkError
        Unusable network settings or an unreachable discovery server.
    SecurityError
        ``SRM_SECURITY`` names an unusable keystore, or this Fast DDS has no security plugins.
    """
    env = os.environ if env is None else env
    adopt_ros_security(env)
    config = config_from_env(env)
    if config.tls is not None:
        check_tls_enclave(config.tls, config.enclave or '', env)
    if config.mode == 'lab' and env.get(_PROBED_ENV) != f'{config.discovery_server}':
        assert config.discovery_server is not None
        if config.tls is not None:
            check_discovery_server_tls(*config.discovery_server, config.tls, config.enclave or '')
        else:
            check_discovery_server(*config.discovery_server)
        env[_PROBED_ENV] = f'{config.discovery_server}'
    configure_environment(config, env)
    if env.get(ENV_SECURITY, '').strip():
        from srm_stand.security import configure_security

        configure_security(env)
    return config


def adopt_ros_security(env: MutableMapping[str, str]) -> None:
    """ROS 2's own ``ROS_SECURITY_ENABLE=true`` (without ``SRM_SECURITY``) is taken as ``--security``.

    rcl alone would run the node without security when the keystore or enclave is missing
    and ``ROS_SECURITY_STRATEGY`` is not ``Enforce`` (its default is ``Permissive``): here the
    keystore goes through the same checks as ``--security``, which then sets ``Enforce``.

    Raises
    ------
    SecurityError
        ``ROS_SECURITY_ENABLE=true`` without ``ROS_SECURITY_KEYSTORE``.
    """
    if env.get(ENV_SECURITY, '').strip() or env.get('ROS_SECURITY_ENABLE', '').strip().lower() != 'true':
        return
    keystore = env.get('ROS_SECURITY_KEYSTORE', '').strip()
    if not keystore:
        raise SecurityError('ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set: '
                            'refusing to start unprotected (give the keystore, or use --security DIR)')
    env[ENV_SECURITY] = keystore


def check_tls_enclave(keystore: Path, enclave: str, env: Mapping[str, str]) -> None:
    """The start-up checks of an enclave used for TLS (files, certificate, key, domain, signatures)."""
    from srm_stand.security import validate_enclave

    try:
        domain = int(env.get('ROS_DOMAIN_ID', '0') or 0)
    except ValueError:
        raise NetworkError(f'ROS_DOMAIN_ID {env.get("ROS_DOMAIN_ID")!r}: not a number') from None
    validate_enclave(keystore, enclave, domain=domain)


def add_launcher_options(parser: object) -> None:
    """``--network``, ``--discovery-server``, ``--network-interface``, ``--security`` for srm run/demo."""
    g = parser.add_argument_group('network (docs/network.md)')  # type: ignore[attr-defined]
    g.add_argument('--network', choices=MODES, default=None,
                   help=f'local (default: every DDS socket on 127.0.0.1) or lab (several hosts through '
                        f'a discovery server); default ${ENV_NETWORK} or local')
    g.add_argument('--discovery-server', metavar='HOST:PORT', default=None,
                   help=f'discovery server of --network lab (srm discovery-server); '
                        f'default ${ENV_DISCOVERY_SERVER}')
    g.add_argument('--network-interface', metavar='ADDR', default=None,
                   help="this host's address on the lab network (default: the one routing to the server)")
    g.add_argument('--tls', metavar='DIR', default=None,
                   help='with --network lab: mutual TLS between the hosts with the certificates of a '
                        'keystore (srm security): authentication and encryption, no per-topic permissions')
    g.add_argument('--security', metavar='DIR', default=None,
                   help='DDS Security keystore (srm security create-keystore): every node authenticates, '
                        'encrypts and obeys its enclave /srm/<node>\'s permissions')


def graph_environment(args: object, nodes: Sequence[str], base: Mapping[str, str] | None = None,
                      ) -> tuple[dict[str, str], dict[str, dict[str, str]]]:
    """Check the launcher's network/security options and return (graph env, per-node env).

    Everything is validated before any node starts: the mode and address, the discovery
    server's answer, and with ``--security`` every node's enclave and the Fast DDS plugins.

    Raises
    ------
    NetworkError, SecurityError
        One line naming the option, address or file.
    """
    base = os.environ if base is None else base
    if not getattr(args, 'security', None):
        base = dict(base)
        adopt_ros_security(base)
    keep = (ENV_NETWORK, ENV_DISCOVERY_SERVER, ENV_INTERFACE, ENV_SECURITY, ENV_TLS, 'ROS_DOMAIN_ID',
            'RMW_IMPLEMENTATION')
    env = {k: v for k, v in base.items() if k in keep}
    for name, opt in ((ENV_NETWORK, 'network'), (ENV_DISCOVERY_SERVER, 'discovery_server'),
                      (ENV_INTERFACE, 'network_interface'), (ENV_SECURITY, 'security'), (ENV_TLS, 'tls')):
        value = getattr(args, opt, None)
        if value is not None:
            env[name] = str(value)
    if env.get(ENV_DISCOVERY_SERVER) and not env.get(ENV_NETWORK):
        env[ENV_NETWORK] = 'lab'
    tls_nodes = [] if not env.get(ENV_TLS) else list(nodes)
    from srm_stand.security import node_enclave

    config = config_from_env({**env, ENV_ENCLAVE: node_enclave(nodes[0]) if nodes else ''})
    per_node: dict[str, dict[str, str]] = {}
    for node in tls_nodes:  # every node's certificate before anything starts
        assert config.tls is not None
        check_tls_enclave(config.tls, node_enclave(node), env)
        per_node[node] = {ENV_ENCLAVE: node_enclave(node)}
    out = {ENV_NETWORK: config.mode}
    if config.mode == 'lab':
        assert config.discovery_server is not None
        if config.tls is not None and tls_nodes:
            check_discovery_server_tls(*config.discovery_server, config.tls, node_enclave(tls_nodes[0]))
            out[ENV_TLS] = str(config.tls)
        elif config.tls is None:
            check_discovery_server(*config.discovery_server)
        out[ENV_DISCOVERY_SERVER] = '{}:{}'.format(*config.discovery_server)
        out[_PROBED_ENV] = f'{config.discovery_server}'
        if config.interface:
            out[ENV_INTERFACE] = config.interface
    keystore_text = env.get(ENV_SECURITY, '').strip()
    if keystore_text:
        from srm_stand.security import configure_security

        keystore = str(Path(keystore_text).expanduser().resolve())
        for node in nodes:
            node_env = {**env, ENV_SECURITY: keystore, 'ROS_SECURITY_ENCLAVE_OVERRIDE': node_enclave(node)}
            configure_security(node_env)  # raises on the first bad enclave / no plugins
            per_node.setdefault(node, {}).update({ENV_SECURITY: keystore,
                                                  'ROS_SECURITY_ENCLAVE_OVERRIDE': node_enclave(node)})
    return out, per_node


# ---------------------------------------------------------------------------------------------
# Socket table (/proc): which addresses a process's sockets are bound to
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SocketEntry:
    """One IP socket of a process, from ``/proc/net/{udp,udp6,tcp,tcp6}``."""

    protocol: str
    address: str
    port: int
    #: TCP state (``'LISTEN'``, ``'ESTABLISHED'``, ...) or ``'UDP'``
    state: str

    @property
    def loopback(self) -> bool:
        """Bound to a loopback address (127.0.0.0/8, ::1, or IPv4-mapped loopback)."""
        addr = ipaddress.ip_address(self.address)
        if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
            addr = addr.ipv4_mapped
        return addr.is_loopback


_TCP_STATES = {1: 'ESTABLISHED', 2: 'SYN_SENT', 3: 'SYN_RECV', 4: 'FIN_WAIT1', 5: 'FIN_WAIT2',
               6: 'TIME_WAIT', 7: 'CLOSE', 8: 'CLOSE_WAIT', 9: 'LAST_ACK', 10: 'LISTEN', 11: 'CLOSING'}


def _socket_inodes(pid: int) -> set[int]:
    inodes = set()
    fd_dir = Path(f'/proc/{pid}/fd')
    try:
        fds = list(fd_dir.iterdir())
    except OSError as exc:
        raise NetworkError(f'{fd_dir}: cannot list ({exc.strerror})') from None
    for fd in fds:
        try:
            target = os.readlink(fd)
        except OSError:
            continue  # closed meanwhile
        if target.startswith('socket:['):
            inodes.add(int(target[8:-1]))
    return inodes


def _address(hex_addr: str) -> str:
    raw = bytes.fromhex(hex_addr)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    words = b''.join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def process_sockets(pids: Sequence[int]) -> dict[int, list[SocketEntry]]:
    """The UDP and TCP sockets of each process, mapped through ``/proc/PID/fd`` inodes.

    Reads the socket tables of the processes' own network namespace
    (``/proc/PID/net/...``), so it also works for processes in another namespace.
    """
    out: dict[int, list[SocketEntry]] = {}
    for pid in pids:
        inodes = _socket_inodes(pid)
        entries: list[SocketEntry] = []
        for proto in ('udp', 'udp6', 'tcp', 'tcp6'):
            table = Path(f'/proc/{pid}/net/{proto}')
            try:
                lines = table.read_text().splitlines()[1:]
            except OSError:
                continue  # no IPv6 in that kernel, or the process exited
            for line in lines:
                cols = line.split()
                if len(cols) < 10 or int(cols[9]) not in inodes:
                    continue
                addr, port = cols[1].rsplit(':', 1)
                state = 'UDP' if proto.startswith('udp') else _TCP_STATES.get(int(cols[3], 16), cols[3])
                entries.append(SocketEntry(proto, _address(addr), int(port, 16), state))
        out[pid] = entries
    return out


# ---------------------------------------------------------------------------------------------
# srm discovery-server
# ---------------------------------------------------------------------------------------------


def find_discovery_server() -> Path:
    """The ``fast-discovery-server`` executable the Fast DDS wheel installs next to Python."""
    import shutil

    candidates = [Path(sys.executable).parent / 'fast-discovery-server']
    found = shutil.which('fast-discovery-server')
    if found:
        candidates.append(Path(found))
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    raise NetworkError('fast-discovery-server not found next to the Python interpreter or on PATH '
                       '(it comes with the ros-fastrtps wheel)')


def discovery_server_main(argv: Sequence[str] | None = None) -> int:
    """``srm discovery-server``: run the Fast DDS discovery server of the lab-network mode."""
    import argparse
    import signal
    import subprocess

    parser = argparse.ArgumentParser(
        prog='srm discovery-server',
        description='Run the Fast DDS discovery server for --network lab (docs/network.md). '
                    'Nodes find each other through it; there is no multicast.')
    parser.add_argument('--listen', default='127.0.0.1', metavar='ADDR',
                        help='IPv4 address of this host to listen on (default 127.0.0.1; '
                             'the lab interface address for other hosts to reach it)')
    parser.add_argument('--port', type=int, default=DEFAULT_DISCOVERY_PORT,
                        help=f'UDP port, or TCP port with --tls (default {DEFAULT_DISCOVERY_PORT})')
    parser.add_argument('--tls', metavar='DIR', default=None,
                        help=f'mutual TLS over TCP with the keystore DIR (enclave {SERVER_ENCLAVE}: '
                             f'srm security create-enclave DIR {SERVER_ENCLAVE})')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    env = dict(os.environ)
    try:
        listen = _ipv4(args.listen, '--listen')
        if not 1 <= args.port <= 65535:
            raise NetworkError(f'--port {args.port}: outside 1..65535')
        kind = socket.SOCK_STREAM if args.tls else socket.SOCK_DGRAM
        with socket.socket(socket.AF_INET, kind) as probe:
            if args.tls:  # as the server's TCP acceptor does: a port in TIME_WAIT is free
                probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind((listen, args.port))
            except OSError as exc:
                raise NetworkError(f'--listen {listen}:{args.port}: cannot bind ({exc.strerror})') from None
        exe = find_discovery_server()
        cmd = [str(exe), '-i', '0', '-l', listen, '-p', str(args.port)]
        if args.tls:
            keystore = Path(args.tls).expanduser().resolve()
            check_tls_enclave(keystore, SERVER_ENCLAVE, env)
            xml = _write_profile(tls_profile_xml(listen, (listen, args.port), keystore, SERVER_ENCLAVE,
                                                 server_side=True))
            cmd = [str(exe), '-i', '0', '-x', str(xml)]
    except (NetworkError, SrmStandError) as exc:
        parser.exit(2, f'srm discovery-server: error: {exc}\n')
    env.pop(_PROFILE_ENV, None)  # the server's transports come from its arguments only
    for name in ('ROS_DISCOVERY_SERVER', 'ROS_SUPER_CLIENT'):
        env.pop(name, None)
    tls_opt = f' --tls {args.tls}' if args.tls else ''
    print(f'srm discovery-server: listening on {listen}:{args.port}{" (TCP + TLS)" if args.tls else ""}; '
          f'on every host: --network lab --discovery-server {listen}:{args.port}{tls_opt} '
          f'(or {ENV_NETWORK}=lab {ENV_DISCOVERY_SERVER}={listen}:{args.port}'
          f'{f" {ENV_TLS}={args.tls}" if args.tls else ""})', flush=True)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL)

    def forward(sig: int, _frame: object) -> None:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)

    signal.signal(signal.SIGINT, forward)
    signal.signal(signal.SIGTERM, forward)
    rc = proc.wait()
    return 0 if rc in (0, -signal.SIGINT, -signal.SIGTERM, 130) else rc
