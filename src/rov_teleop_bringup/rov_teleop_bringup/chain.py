"""Run the whole teleoperation chain on a recorded session and record what comes out.

simulator -> bridge -> mapping -> gesture (-> landmarks, for image sessions), each node a
real process (or all composed in one process on one executor), talking real DDS and real
MAVLink over loopback. The session bag is replayed into the chain by bag_play and the
outputs are recorded by bag_record, so a run is itself a rosbag2 bag that the golden
comparison and the run summary read.
"""
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import functools
from pathlib import Path
import shutil
import subprocess
import sys
import time

from ament_index_python.packages import get_package_share_directory
from rov_common.processes import executable, free_port, Process
import yaml

# What a run records: the session's inputs (to align on), every command, what the
# vehicle reports and the simulator's ground truth.
SESSION_INPUTS = ['/head/pose', '/hand/landmarks', '/joy']
RECORDED_TOPICS = [
    *SESSION_INPUTS, '/hand/state', '/cmd_vel', '/cmd_depth', '/cmd_camera_tilt',
    '/cmd_gripper', '/engaged', '/vehicle/state', '/depth', '/odom', '/joint_states',
    '/mavlink_bridge/command_latency/velocity', '/mavlink_bridge/command_latency/tilt',
    '/mavlink_bridge/command_latency/gripper',
    '/sim_node/odom', '/sim_node/joint_states', '/sim_node/grasped', '/sim_node/objects',
]
SIM = 'sim_node'
BRIDGE = 'mavlink_bridge'
# node name -> (package, executable, parameter file in share/<package>/config), the
# same as launch/teleop.launch.xml starts them.
EXECUTABLES = {
    SIM: ('rov_sim', 'sim_node', 'sim.yaml'),
    BRIDGE: ('rov_mavlink_bridge', 'bridge_node', 'bridge.yaml'),
    'mapping_node': ('rov_teleop_mapping', 'mapping_node', 'mapping.yaml'),
    'gesture_node': ('rov_teleop_perception', 'gesture_node', 'gesture.yaml'),
    'landmark_node': ('rov_teleop_perception', 'landmark_node', 'landmark.yaml'),
}
# How long the chain may take to come up: the vehicle to be seen by the bridge, and every
# session topic to have its subscribers before the player starts (so no frame is lost).
NODE_START_TIMEOUT = 60.0
# Session topics of camera images bring the landmark node in. The run does not record
# them: they are the session's, and large.
IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')


def default_session() -> Path:
    """Return the bundled session (installed from the repository bags/ with the bringup)."""
    return Path(get_package_share_directory('rov_teleop_bringup')) / 'bags' / 'operator_session'


def config_file(node: str) -> Path:
    """Return the installed default parameter file of one of the chain's nodes."""
    package, _, name = EXECUTABLES[node]
    return Path(get_package_share_directory(package)) / 'config' / name


def world_for(session: Path) -> Path | None:
    """Return the simulator world a session was scripted in (config/<session>_world.yaml)."""
    path = Path(get_package_share_directory('rov_teleop_bringup')) / 'config' / \
        f'{session.name}_world.yaml'
    return path if path.is_file() else None


def played_topics(session: Path, topics: Sequence[str] | None = None) -> dict[str, str]:
    """Return {topic: message type} of what is played from a session bag."""
    from rov_bag_tools.bagio import BagError, BagReader
    try:
        with BagReader(session) as reader:
            found = {name: info.msgtype for name, info in reader.topics.items()}
    except BagError as err:
        raise ChainError(f'cannot read the session: {err}') from None
    return {t: kind for t, kind in sorted(found.items()) if topics is None or t in topics}


def subscribers_to_wait_for(topic: str) -> int:
    """Return how many subscribers a played topic has once the chain is up.

    One node of the chain consumes it, and the recorder too where the run records it.
    The recorder subscribes only once it has seen the player's publisher (as `ros2 bag
    record` does), so waiting for the consumer alone let the player start while the
    recorder was still discovering it: on a loaded machine a run once lost its first
    1.5 s of inputs, and its whole session clock was off by that much.
    """
    return 1 + (topic in RECORDED_TOPICS)



@dataclass
class ChainConfig:
    """One run of the chain."""

    session: Path
    out_dir: Path
    composed: bool = False
    # None: start rov_sim and connect to it; otherwise a MAVLink URL of another vehicle.
    connection: str | None = None
    rate: float = 1.0
    # Extra seconds recorded after the session ends, so the vehicle's last reaction lands.
    tail: float = 3.0
    arm: bool = True
    mode: str = 'alt_hold'
    video: str | None = None
    # Simulator parameter file laid over sim.yaml (None: the session's own world file,
    # config/<session name>_world.yaml, where there is one).
    world: Path | None = None
    # Topics of the session to play (None: all of them).
    play_topics: list[str] | None = None
    extra_params: dict[str, dict[str, object]] = field(default_factory=dict)
    quiet: bool = True


class ChainError(RuntimeError):
    """The chain could not be brought up or the session could not be played."""


class ChainRun:
    """Bring the chain up, play the session through it, record, and take it down."""

    def __init__(self, config: ChainConfig,
                 progress: Callable[[str], None] | None = None) -> None:
        self.config = config
        self.progress = progress or (lambda text: None)
        self.log_dir = config.out_dir / 'logs'
        self.bag_path = config.out_dir / 'run_bag'
        self.processes: list[Process] = []

    @functools.cached_property
    def played(self) -> dict[str, str]:
        """Return {topic: message type} of what the run plays from the session."""
        return played_topics(self.config.session, self.config.play_topics)

    @functools.cached_property
    def images(self) -> list[str]:
        """Return the played camera topics: they bring the landmark node in.

        Empty where a video or a camera replaces the session's operator.
        """
        if self.config.video:
            return []
        return [t for t, kind in self.played.items() if kind in IMAGE_TYPES]

    # -- nodes ------------------------------------------------------------------------
    def node_params(self, port: int) -> dict[str, dict[str, object]]:
        """Parameters per node name, as one ROS parameter file serves them all."""
        connection = self.config.connection or f'tcp:127.0.0.1:{port}'
        params: dict[str, dict[str, object]] = {
            BRIDGE: {'connection': connection},
            'mapping_node': {},
            'gesture_node': {},
        }
        if self.config.connection is None:
            params[SIM] = {'tcp_port': port, 'udp_port': 0}
        if self.config.video:
            # A clip shorter than the session keeps the operator in view by looping.
            params['landmark_node'] = {'source': self.config.video,
                                       'source_loop': not self.config.video.startswith(
                                           'camera:')}
        elif self.images:
            params['landmark_node'] = {}   # it subscribes to the played image topics
        for node, extra in self.config.extra_params.items():
            params.setdefault(node, {}).update(extra)
        return params

    def sim_param_files(self) -> list[Path]:
        """Return the simulator's parameter files: sim.yaml, then the session's world."""
        if self.config.connection is not None:
            return []
        world = self.config.world or world_for(self.config.session)
        return [config_file(SIM)] + ([world] if world else [])

    def write_params(self, params: dict[str, dict[str, object]]) -> Path:
        path = self.log_dir / 'params.yaml'
        path.write_text(yaml.safe_dump(
            {node: {'ros__parameters': values} for node, values in params.items()}))
        return path

    def start_nodes(self) -> None:
        params = self.node_params(free_port())
        files = [config_file(node) for node in params if node != SIM]
        files += self.sim_param_files()
        files.append(self.write_params(params))
        ros = ['--ros-args']
        for path in files:
            ros += ['--params-file', str(path)]
        if self.config.composed:
            argv = [executable('rov_teleop_bringup', 'teleop_composed')]
            if SIM not in params:
                argv.append('--no-sim')
            if 'landmark_node' in params:
                argv.append('--landmarks')
            self.processes.append(Process('teleop_composed', argv + ros,
                                          self.log_dir / 'teleop_composed.log'))
            return
        for node in EXECUTABLES:  # vehicle side first, so there is a vehicle to talk to
            if node in params:
                package, exe, _ = EXECUTABLES[node]
                self.processes.append(Process(node, [executable(package, exe), *ros],
                                              self.log_dir / f'{node}.log'))

    def check_alive(self) -> None:
        for proc in self.processes:
            if not proc.alive():
                raise ChainError(f'{proc.name} exited with code {proc.proc.returncode}:\n'
                                 f'{proc.tail()}')

    # -- vehicle ----------------------------------------------------------------------
    def prepare_vehicle(self) -> None:
        """Wait for the bridge to see the vehicle, then arm it and set the mode."""
        from rov_teleop_bringup.chain_client import VehicleClient
        with VehicleClient(BRIDGE) as client:
            deadline = time.monotonic() + NODE_START_TIMEOUT
            while not client.connected():
                self.check_alive()
                if time.monotonic() > deadline:
                    raise ChainError('the bridge did not report a connected vehicle within '
                                     f'{NODE_START_TIMEOUT:.0f} s')
                client.spin(0.1)
            self.progress('vehicle connected')
            if self.config.arm:
                ok, message = client.call_mode(self.config.mode)
                if not ok:
                    raise ChainError(f'mode {self.config.mode} refused: {message}')
                self.progress(f'mode {self.config.mode}: {message}')
                ok, message = client.call_arm(True)
                if not ok:
                    raise ChainError(f'arming refused: {message}')
                self.progress(f'armed: {message}')

    # -- session ----------------------------------------------------------------------
    def run(self) -> Path:
        """Play the session through the chain; returns the recorded bag."""
        cfg = self.config
        if self.bag_path.exists():
            shutil.rmtree(self.bag_path)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        try:
            self.progress('starting nodes' + (' (composed)' if cfg.composed else ''))
            self.start_nodes()
            recorder = Process('bag_record', [
                executable('rov_bag_tools', 'bag_record'), '--out', str(self.bag_path),
                '--topics', *RECORDED_TOPICS], self.log_dir / 'bag_record.log')
            self.processes.append(recorder)
            self.prepare_vehicle()
            self.progress(f'playing {cfg.session.name} at rate {cfg.rate}')
            player = subprocess.run(
                [executable('rov_bag_tools', 'bag_play'), str(cfg.session),
                 '--rate', str(cfg.rate),
                 '--restamp', '--wait-timeout', str(NODE_START_TIMEOUT),
                 *(['--wait-for', *(f'{t}={subscribers_to_wait_for(t)}' for t in self.played)]
                   if self.played else []),
                 *(['--topics', *cfg.play_topics] if cfg.play_topics else [])],
                stdout=None if not cfg.quiet else subprocess.PIPE,
                stderr=None if not cfg.quiet else subprocess.STDOUT, text=True)
            if player.returncode != 0:
                raise ChainError(f'bag_play failed ({player.returncode}):\n'
                                 f'{(player.stdout or "")[-3000:]}')
            self.check_alive()
            time.sleep(cfg.tail)
        finally:
            self.stop()
        if not (self.bag_path / 'metadata.yaml').is_file():
            raise ChainError(f'the recorder left no bag at {self.bag_path}:\n'
                             f'{recorder.tail()}')
        return self.bag_path

    def stop(self) -> None:
        # Recorder last, so it sees the neutral commands the nodes send as they stop.
        for proc in [p for p in self.processes if p.name != 'bag_record'] + [
                p for p in self.processes if p.name == 'bag_record']:
            proc.stop()


def stderr_progress(text: str) -> None:
    print(f'[chain] {text}', file=sys.stderr, flush=True)
