# SPDX-License-Identifier: Apache-2.0
"""Run the whole teleoperation chain on a recorded session and record what comes out.

simulator -> bridge -> mapping -> gesture (-> landmarks, for image sessions), each node a
real process (or all composed in one process on one executor), talking real DDS and real
MAVLink over loopback. The session bag is replayed into the chain by bag_play and the
outputs are recorded by bag_record, so a run is itself a rosbag2 bag that the golden
comparison and the run summary read.

Each run is a ROS graph of its own: it leases a ROS domain id that nothing on this host
uses (rov_common.domains), unless the user set ROS_DOMAIN_ID, holds it for the whole run
and exports it to every process it starts, its own client included. Two runs on one host
therefore never see each other's topics, and a run never publishes into a live stack on
domain 0.

Inputs are checked before anything starts: the session bag is read to its end, and a
video or camera is opened and one frame read. While the session plays, the runner
supervises the nodes: a bridge that dies is started again (as the launch file respawns
it) and counted, any other node that dies, or a perception source the landmark node
reports unusable, stops the run at once.

A run stops one way, at its end, on an error or on `interrupt` (the main job's SIGINT,
SIGTERM and SIGHUP): the operator input (bag_play) first, then, once the mapping node has
gone neutral on the lost input, every node at once (the bridge sends neutral to the
vehicle as it stops), then the recorder, which closes the run bag, then the tether's
namespaces. Every process of the run gets SIGTERM from the kernel if the runner dies
without that chance (rov_common.processes).
"""
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import functools
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import threading
import time

from ament_index_python.packages import get_package_share_directory
from rov_common.domains import DomainLease, isolated_domain
from rov_common.processes import end_with_parent, executable, free_port, Process, stop_all
import yaml

from rov_teleop_bringup.graph import launch_nodes, launch_path, LaunchNode

# What a run records: the session's inputs (to align on), every command, what the
# vehicle reports and the simulator's ground truth.
SESSION_INPUTS = ['/head/pose', '/hand/landmarks', '/joy']
RECORDED_TOPICS = [
    *SESSION_INPUTS, '/hand/state', '/cmd_vel', '/cmd_depth', '/cmd_camera_tilt',
    '/cmd_gripper', '/engaged', '/vehicle/state', '/vehicle/status_text', '/depth', '/odom',
    '/joint_states',
    '/mavlink_bridge/command_latency/velocity', '/mavlink_bridge/command_latency/tilt',
    '/mavlink_bridge/command_latency/gripper',
    '/sim_node/odom', '/sim_node/joint_states', '/sim_node/grasped', '/sim_node/objects',
]
# The recorded topics whose first value is published once, at start-up (LATCHED).
LATCHED_RECORDED = ['/engaged', '/vehicle/state', '/sim_node/grasped']
SIM = 'sim_node'
BRIDGE = 'mavlink_bridge'
# Which nodes, their parameter files, remappings and respawns: launch/teleop.launch.xml,
# read by rov_teleop_bringup.graph (ChainRun.launched).
# How long the chain may take to come up: the vehicle to be seen by the bridge, and every
# session topic to have its subscribers before the player starts (so no frame is lost).
NODE_START_TIMEOUT = 60.0
# Session topics of camera images bring the landmark node in. The run does not record
# them: they are the session's, and large.
IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')
# What the landmark node publishes for every frame it processed, with the frame's stamp:
# the player sends a session's next camera frame once it came (bag_play --pace).
PACE_ANSWER = '/hand/landmarks'
# Frames per second of a video or camera the landmark node republishes for the console
# (ChainConfig.publish_camera): the console's own max_fps.
CAMERA_VIEW_RATE = 15.0
# On simulated time the simulator runs at --rate at most: slower while the bridge's
# command latency (input stamp to MAVLink send, simulated s) exceeds this, so a busy CPU
# slows the run instead of changing it (rov_sim.pacing; the input timeouts are 0.5 s).
MAX_LAG = 0.15
# And never more than this ahead of what the chain has caught up with (the player's
# progress, the bridge's MANUAL_CONTROL, new commands): a stall anywhere stops simulated
# time instead of firing a 0.5 s timeout (rov_sim.pacing.ClockGate).
GATE_LEAD = 0.15
# How often the simulator publishes /clock on simulated time (Hz of it): every node takes
# every message, so at 100 Hz (a physics step) /clock was most of a composed process's work.
CLOCK_RATE = 50.0
# Nice value of video_node (ChainConfig.rov_camera), as of the simulator's camera thread.
VIDEO_NICE = 10
# Frame rate of the ROV camera in the main job, the camera's own: on two cores the control
# chain does not pay for it (bench_rov_camera; 15 fps is the fallback, docs/rov_sim.md).
ROV_CAMERA_FPS = 30.0
# How often the runner looks at its nodes while the session plays (s).
SUPERVISE_PERIOD = 0.2
# A bridge that keeps dying is not respawned for ever: the run then fails. (Whether a node
# respawns, and after how long, is the launch file's respawn and respawn_delay.)
MAX_BRIDGE_RESPAWNS = 5
# The stop (s): the mapping node's neutral after its input is lost (its joy_timeout is
# 0.5 s) and the player's end, both from the player's SIGINT; the nodes' own stop (2 s
# each, at once); the recorder's close. In all 4.5 s at most: a run ends within 5 s.
STOP_NEUTRAL = 1.0
STOP_PLAYER = 1.0
STOP_NODES = 2.0
STOP_RECORDER = 1.5


class StopPhases:
    """How long each step of a run's stop took, for one progress line."""

    def __init__(self) -> None:
        self.start = self._last = time.monotonic()
        self.took: dict[str, float] = {}

    def done(self, step: str) -> None:
        now = time.monotonic()
        self.took[step] = now - self._last
        self._last = now

    def text(self) -> str:
        steps = ', '.join(f'{step} {took:.1f}' for step, took in self.took.items())
        return f'stopped in {self._last - self.start:.1f} s ({steps})'


def default_session() -> Path:
    """Return the bundled session (installed from the repository bags/ with the bringup)."""
    return Path(get_package_share_directory('rov_teleop_bringup')) / 'bags' / 'operator_session'


def config_file(node: str) -> Path:
    """Return the installed default parameter file of one of the chain's nodes."""
    for launched in launch_nodes({'use_sim': True, 'camera': True}):
        if launched.name == node:
            return launched.param_files[0]
    raise KeyError(f'{node} is not a node of {launch_path()}')


def world_for(session: Path) -> Path | None:
    """Return the simulator world a session was scripted in (config/<session>_world.yaml)."""
    path = Path(get_package_share_directory('rov_teleop_bringup')) / 'config' / \
        f'{session.name}_world.yaml'
    return path if path.is_file() else None


def check_session(session: Path) -> int:
    """Read a session bag to its end; return its message count or raise ChainError.

    A truncated or damaged bag must stop the run before any node starts, not half way
    through the replay.
    """
    from rov_bag_tools.bagio import BagError, BagReader
    remedy = ('use a complete bag (re-record it; the bundled session is regenerated with '
              '`session_generate --force --out DIR`)')
    if not (session / 'metadata.yaml').is_file():
        raise ChainError(f'no rosbag2 session at {session} (no metadata.yaml): {remedy}')
    try:
        with BagReader(session) as reader:
            promised = reader.message_count
            read = sum(1 for _ in reader.messages())
    except BagError as err:
        # bagio's hint names bag_play's --recover, which the runner does not offer: a
        # session is played whole or not at all.
        reason = re.sub(r'; pass --recover[^;]*', '', str(err))
        raise ChainError(f'the session bag cannot be played: {reason}; {remedy}') from None
    if read < promised:
        raise ChainError(f'the session bag {session} is incomplete: {read} of {promised} '
                         f'messages readable; {remedy}')
    if read == 0:
        raise ChainError(f'the session bag {session} holds no messages; {remedy}')
    return read


def check_video_source(spec: str) -> None:
    """Open a video file or a camera (camera:N) with OpenCV and read one frame.

    Raises ChainError with one line when it cannot: the landmark node would only log
    'cannot open' while the run played a session with nobody in it.
    """
    # OpenCV's backends log every probe they try (V4L2, obsensor) to stderr; the one line
    # this raises says what matters.
    os.environ.setdefault('OPENCV_LOG_LEVEL', 'SILENT')
    import cv2
    if hasattr(cv2, 'setLogLevel'):
        cv2.setLogLevel(0)
    if spec.startswith('camera:'):
        index = spec.split(':', 1)[1]
        if not index.isdigit():
            raise ChainError(f'bad camera {spec!r}: use camera:N, N an integer')
        what, capture = f'camera {index}', cv2.VideoCapture(int(index))
    else:
        path = Path(spec).expanduser()
        if not path.is_file():
            raise ChainError(f'video not found: {spec}')
        what, capture = f'video {spec}', cv2.VideoCapture(str(path))
    try:
        if not capture.isOpened():
            raise ChainError(f'OpenCV cannot open the {what} (no such device, or not a '
                             'video it can decode)')
        ok, frame = capture.read()
        if not ok or frame is None or frame.size == 0:
            raise ChainError(f'the {what} gives no frames (not a video OpenCV can decode, '
                             'or the camera is busy)')
    finally:
        capture.release()


def played_topics(session: Path, topics: Sequence[str] | None = None) -> dict[str, str]:
    """Return {topic: message type} of what is played from a session bag."""
    from rov_bag_tools.bagio import BagError, BagReader
    try:
        with BagReader(session) as reader:
            found = {name: info.msgtype for name, info in reader.topics.items()}
    except BagError as err:
        raise ChainError(f'cannot read the session: {err}') from None
    return {t: kind for t, kind in sorted(found.items()) if topics is None or t in topics}


def session_position(session: Path, run_bag: Path,
                     topic: str = '/joy') -> tuple[float | None, float]:
    """Return (how far the run got into the session, the session's length), in s of it.

    How far: from the session's start to the last message of `topic` the run recorded
    (header stamps: the player restamps them on its clock as it plays them);
    None where the run recorded none (stopped before the session started).
    """
    from rov_bag_tools.bagio import BagError, BagReader
    try:
        with BagReader(session) as played:
            length = played.duration_ns * 1e-9
            first = next(iter(played.messages([topic])), None)
            offset = (first.stamp_ns - played.start_ns) * 1e-9 if first else 0.0
        with BagReader(run_bag) as run:
            stamps = [_stamp_ns(run.decode(m)) for m in run.messages([topic])]
    except (BagError, OSError, StopIteration):
        return None, 0.0
    stamps = [t for t in stamps if t]
    if not stamps:
        return None, length
    return offset + (max(stamps) - min(stamps)) * 1e-9, length


def _stamp_ns(msg) -> int:
    stamp = msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def video_argv(argv: list[str]) -> list[str]:
    """Run the ROV camera's receiver niced: on a small machine the commands come first."""
    nice = shutil.which('nice')
    return [nice, '-n', str(VIDEO_NICE), *argv] if nice else argv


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
    # Play the session again and again until end_session(): for a caller that needs the
    # chain up for as long as it takes, however slow the machine.
    loop: bool = False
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
    # ROS domain of the run: None takes ROS_DOMAIN_ID where the user set it, else leases
    # a free one for the run.
    domain_id: int | None = None
    # Start the bridge again when it dies mid-run (separate processes only).
    respawn_bridge: bool = True
    # A tether profile (preset name or YAML file, docs/tether.md): the simulator's MAVLink
    # then goes through tether_relay (UDP, as BlueOS sends it to the topside), the vehicle
    # in a namespace of its own and the rest of the run in another where namespaces can be
    # made (rov_tether.main_job), else on loopback; the profile's outages count from the
    # start of the session.
    tether: str | None = None
    # A reason to keep the tether on loopback even where namespaces can be made.
    tether_loopback: str | None = None
    # With a video or camera: the landmark node publishes its frames as
    # image_raw/compressed (CAMERA_VIEW_RATE), for the operator console to show.
    publish_camera: bool = False
    # Start the operator console in the run's graph on this TCP port (0: a free one).
    console_port: int | None = None
    # The ROV camera: the simulator renders it and streams RTP/H.264 to a free UDP port on
    # loopback (as a BlueROV2 streams to the topside's port 5600), and video_node receives
    # it and publishes camera/* for the console. With another vehicle (connection),
    # video_node listens where BlueOS sends (UDP 5600). Not across a tether's namespaces.
    rov_camera: bool = False


class ChainError(RuntimeError):
    """The chain could not be brought up or the session could not be played."""


class ChainStoppedError(BaseException):
    """The run was stopped before its end (ChainRun.interrupt: a signal to the main job).

    A BaseException, as KeyboardInterrupt is: raised from a signal handler into whatever
    the runner is doing, it must pass through the libraries' `except Exception` (a bag
    reader that took it for a damaged chunk reported the bundled session as unreadable).
    """


class ChainRun:
    """Bring the chain up, play the session through it, record, and take it down."""

    def __init__(self, config: ChainConfig,
                 progress: Callable[[str], None] | None = None) -> None:
        self.config = config
        self.progress = progress or (lambda text: None)
        self.log_dir = config.out_dir / 'logs'
        self.bag_path = config.out_dir / 'run_bag'
        self.processes: list[Process] = []
        self.domain_id: int | None = None
        self.domain_source = ''
        self.bridge_respawns = 0
        self._lease: DomainLease | None = None
        self._client = None
        self._rearm = False
        self.relay = None  # rov_tether.launch.RelayHandle with a tether
        self.tether = None  # rov_tether.main_job.MainJobTether
        self.tether_counters: dict[str, object] | None = None
        self._end_session = threading.Event()
        # Why the run was stopped before its end (interrupt), and whether it is already
        # taking itself down (a stop then only waits for that to finish).
        self.stopped_by: str | None = None
        self._taking_down = False
        self.console_url: str | None = None

    def end_session(self) -> None:
        """End the replay where it is, from any thread; the run then ends as at its end.

        For a caller that needs only the first part of a session (a test that has seen
        what it waits for): the tail is still recorded and the nodes stop as usual.
        """
        self._end_session.set()

    def interrupt(self, why: str) -> None:
        """Stop the run now, as a signal to the main job does; from its main thread only.

        Raises ChainStoppedError into whatever the runner is doing (as Ctrl-C does), unless it
        is already taking the run down: that then goes on to its end.
        """
        if self.stopped_by is None:
            self.stopped_by = why
        if not self._taking_down:
            raise ChainStoppedError(why)

    def player_env(self) -> dict[str, str]:
        """Return what the player needs beyond the run's environment.

        Played camera frames (0.9 MB for 640x480 bgr8) do not fit Fast DDS's default
        shared-memory segment: fragmented over best effort, more than half were lost
        between two processes (docs/perception.md). The publisher's segment is where the
        frames are written, so the player takes the large-image profile.
        """
        if not self.images or 'FASTRTPS_DEFAULT_PROFILES_FILE' in os.environ:
            return {}
        profile = Path(get_package_share_directory('rov_teleop_perception')) / 'config' / \
            'fastdds_large_images.xml'
        return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)} if profile.is_file() else {}

    @property
    def env(self) -> dict[str, str]:
        """Environment every process of the run gets on top of the runner's own."""
        env = {'ROS_DOMAIN_ID': str(self.domain_id)}
        if getattr(self, 'tether', None) is not None:
            env.update(self.tether.process_env())
        # MediaPipe, TensorFlow Lite and absl log to stderr from C++; only real errors
        # are worth a line in the node logs (warnings there carry nothing for a run).
        env.update({key: os.environ.get(key, value) for key, value in (
            ('GLOG_minloglevel', '2'), ('TF_CPP_MIN_LOG_LEVEL', '2'),
            ('ABSL_MIN_LOG_LEVEL', '2'))})
        return env

    def take_domain(self) -> int:
        """Take the run's ROS domain: configured, ROS_DOMAIN_ID, or a leased free one."""
        if self.config.domain_id is not None:
            self.domain_id, self.domain_source = self.config.domain_id, 'configured'
        else:
            self.domain_id, self._lease = isolated_domain()
            self.domain_source = ('leased, free on this host' if self._lease
                                  else 'from ROS_DOMAIN_ID')
        return self.domain_id

    def release_domain(self) -> None:
        if self._lease is not None:
            self._lease.close()
            self._lease = None

    @property
    def sim_time(self) -> bool:
        """Whether the run is on simulated time: any --rate but 1 (docs/chain.md)."""
        return self.config.rate != 1.0

    def check_rate(self) -> None:
        """Refuse, in one line, a rate other than 1 where something runs in real time."""
        cfg = self.config
        if not self.sim_time:
            return
        if not cfg.rate > 0:
            raise ChainError(f'--rate {cfg.rate:g}: the rate must be above 0')
        real_time = ('--connection: a real vehicle or SITL' if cfg.connection else
                     '--tether: the relay delays and cuts on the wall clock' if cfg.tether
                     else '--video/--camera: frames come on the wall clock' if cfg.video
                     else None)
        if real_time:
            raise ChainError(f"--rate {cfg.rate:g} needs the simulator's clock, but "
                             f'{real_time} runs in real time; use --rate 1')

    def check_inputs(self) -> None:
        """Check the session and the video or camera before anything is started."""
        self.check_rate()
        check_session(self.config.session)
        if self.config.video:
            check_video_source(self.config.video)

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
    def launch_args(self, port: int = 0) -> dict[str, object]:
        """Return the launch file's arguments for this run."""
        return {'use_sim': self.config.connection is None,
                'camera': bool(self.config.video or self.images),
                'rov_camera': self.rov_camera,
                'connection': self.connection(port)}

    @property
    def rov_camera(self) -> bool:
        """Whether the run receives the ROV's camera (not across a tether's namespaces)."""
        return self.config.rov_camera and (self.tether is None or
                                           self.tether.mode != 'namespaces')

    def connection(self, port: int) -> str:
        """Return the bridge's MAVLink URL (port: the simulator's TCP port)."""
        if self.tether is not None:
            return self.tether.bridge_connection
        return self.config.connection or f'tcp:127.0.0.1:{port}'

    def launched(self, port: int = 0) -> list[LaunchNode]:
        """Return the nodes the launch file starts for this run, in its order."""
        return launch_nodes(self.launch_args(port))

    def node_params(self, port: int) -> dict[str, dict[str, object]]:
        """Parameters per node name, as one ROS parameter file serves them all."""
        params: dict[str, dict[str, object]] = {
            node.name: dict(node.params) for node in self.launched(port)}
        params[BRIDGE]['connection'] = self.connection(port)
        if self.config.connection is None:
            params[SIM] = {'tcp_port': port, 'udp_port': 0}
            if self.tether is not None:
                params[SIM]['udp_out'] = self.tether.sim_udp_out
        if self.config.video:
            # A clip shorter than the session keeps the operator in view by looping.
            params['landmark_node'] = {'source': self.config.video,
                                       'source_loop': not self.config.video.startswith(
                                           'camera:')}
            if self.config.publish_camera:
                params['landmark_node']['source_image_rate'] = CAMERA_VIEW_RATE
        if self.sim_time:
            # Simulated time: the simulator runs at the rate and is the /clock source;
            # every node's timers, timeouts and stamps follow it.
            for values in params.values():
                values['use_sim_time'] = True
            if SIM in params:
                params[SIM].update(speed=float(self.config.rate), publish_clock=True,
                                   pace_max_lag=MAX_LAG, gate_lead=GATE_LEAD,
                                   clock_rate=CLOCK_RATE)
        if self.rov_camera:
            if self.config.connection is None:
                video_port = free_port('udp')
                params[SIM].update(video_udp=f'127.0.0.1:{video_port}',
                                   camera_fps=ROV_CAMERA_FPS)
                params['video_node'].update(port=video_port, address='127.0.0.1')
        for node, extra in self.config.extra_params.items():
            params.setdefault(node, {}).update(extra)
        return params

    def sim_param_files(self) -> list[Path]:
        """Return the simulator's parameter files: sim.yaml, then the session's world."""
        if self.config.connection is not None:
            return []
        world = self.config.world or world_for(self.config.session)
        sim = [n for n in self.launched() if n.name == SIM]
        return [*(sim[0].param_files if sim else ()), *([world] if world else [])]

    def write_params(self, params: dict[str, dict[str, object]]) -> Path:
        path = self.log_dir / 'params.yaml'
        path.write_text(yaml.safe_dump(
            {node: {'ros__parameters': values} for node, values in params.items()}))
        return path

    def start_nodes(self) -> None:
        port = free_port()
        launched = self.launched(port)
        params = self.node_params(port)
        files = [f for node in launched if node.name != SIM for f in node.param_files]
        files += self.sim_param_files()
        files.append(self.write_params(params))
        ros = ['--ros-args']
        for path in files:
            ros += ['--params-file', str(path)]
        if self.config.composed:
            # The composed process reads the launch file too, with the same arguments.
            args = self.launch_args(port)
            argv = [executable('rov_teleop_bringup', 'teleop_composed'),
                    *(['--no-sim'] if not args['use_sim'] else []),
                    *(['--landmarks'] if args['camera'] else [])]
            self.processes.append(Process('teleop_composed', argv + ros,
                                          self.log_dir / 'teleop_composed.log', self.env))
            for node in launched:   # the topside's video receiver is a process apart
                if node.name == 'video_node':
                    self.processes.append(Process('video_node', video_argv(
                        [executable(node.package, node.executable), *ros, *node.ros_args()]),
                        self.log_dir / 'video_node.log', self.env))
            return
        for node in launched:  # the launch file's order: the vehicle side first
            argv = [executable(node.package, node.executable), *ros, *node.ros_args()]
            if node.name == SIM and self.tether is not None:
                argv = self.tether.vehicle_argv(argv)  # the vehicle's own host
            if node.name == 'video_node':
                argv = video_argv(argv)
            self.processes.append(Process(node.name, argv,
                                          self.log_dir / f'{node.name}.log', self.env))

    def start_console(self) -> str:
        """Start the operator console in the run's graph; return its URL once it serves."""
        # On simulated time the console's ages and the grasp's timing follow /clock too.
        clock = ['-p', 'use_sim_time:=true'] if self.sim_time else []
        proc = Process('console_node', [
            executable('rov_teleop_console', 'console_node'), '--ros-args', '-p',
            f'port:={self.config.console_port}', *clock], self.log_dir / 'console_node.log',
            self.env)
        self.processes.append(proc)
        # With the console the operator's gamepad feels the grasp (docs/console.md); the
        # simulator's jaw stands in for the jaw sensor a real Newton gripper lacks.
        jaw = ['-p', 'jaw_topic:=sim_node/joint_states'] if self.config.connection is None \
            else []
        self.processes.append(Process('grasp_feedback_node', [
            executable('rov_teleop_mapping', 'grasp_feedback_node'), '--ros-args', *jaw, *clock],
            self.log_dir / 'grasp_feedback_node.log', self.env))
        deadline = time.monotonic() + NODE_START_TIMEOUT
        while time.monotonic() < deadline and proc.alive():
            for line in proc.output().splitlines():
                if line.startswith('console: http'):
                    self.console_url = line.split(' ', 1)[1].strip()
                    return self.console_url
            time.sleep(0.1)
        raise ChainError(f'the console did not start:\n{proc.tail(2000)}')

    def check_alive(self) -> None:
        for proc in self.processes:
            if not proc.alive():
                raise ChainError(f'{proc.name} exited with code {proc.proc.returncode}:\n'
                                 f'{proc.tail()}')

    def supervise(self) -> None:
        """Respawn a dead bridge; raise ChainError for any other dead node or bad source.

        Raises ChainStoppedError for a stop that interrupt() noted but whose exception was
        lost where the signal landed: in an at-fork hook (logging's, while a node is
        started), a finalizer or a weakref callback, Python prints it as "Exception
        ignored" and goes on, and the run once played its whole session after a SIGTERM.
        """
        if self.stopped_by is not None and not self._taking_down:
            raise ChainStoppedError(self.stopped_by)
        respawning = {n.name: n.respawn_delay for n in self.launched() if n.respawn}
        for i, proc in enumerate(self.processes):
            if proc.alive():
                continue
            if proc.name == BRIDGE and proc.name in respawning and \
                    self.config.respawn_bridge and self.bridge_respawns < MAX_BRIDGE_RESPAWNS:
                self.bridge_respawns += 1
                code = proc.stop()
                self.progress(f'{BRIDGE} exited with code {code}: respawning it '
                              f'(respawn {self.bridge_respawns})')
                time.sleep(respawning[proc.name])
                self.processes[i] = Process(
                    BRIDGE, proc.argv,
                    self.log_dir / f'{BRIDGE}.respawn{self.bridge_respawns}.log', self.env)
                if self._client is not None:
                    self._client.state = {}  # the dead bridge's state is stale
                self._rearm = self.config.arm
                continue
            raise ChainError(f'{proc.name} exited with code {proc.proc.returncode}:\n'
                             f'{proc.tail()}')
        client = self._client
        if client is None:
            return
        if client.source_error:
            raise ChainError(f'the landmark node reports its source unusable: '
                             f'{client.source_error}')
        if self._rearm and client.connected():
            # A respawned bridge takes mode and arming from the vehicle's heartbeat; a
            # vehicle that disarmed meanwhile (pilot-input failsafe) is armed again.
            self._rearm = False
            if not client.armed():
                ok, message = client.call_mode(self.config.mode)
                self.progress(f'after the respawn: mode {self.config.mode}: {message}')
                ok, message = client.call_arm(True)
                self.progress(f'after the respawn: {"armed" if ok else "arming refused"}: '
                              f'{message}')
            else:
                self.progress('after the respawn: the vehicle is still armed')

    # -- vehicle ----------------------------------------------------------------------
    def prepare_vehicle(self) -> None:
        """Wait for the bridge to see the vehicle, then arm it and set the mode."""
        client = self._client
        deadline = time.monotonic() + NODE_START_TIMEOUT
        while not client.connected():
            self.supervise()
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
        self._rearm = False

    def wait_for_recorder(self) -> None:
        """Wait until the recorder subscribes to the latched state the chain publishes.

        A latched topic's first value (engaged False, nothing grasped) is published once,
        at start-up. The recorder finds topics by discovery; one that subscribed only after
        the session had changed the state recorded the new value alone, and the golden
        comparison saw an event sequence without its start (a parallel suite, 2026-12-24).
        """
        node = self._client.node
        deadline = time.monotonic() + NODE_START_TIMEOUT
        while True:
            missing = [t for t in LATCHED_RECORDED if node.count_publishers(t) and not any(
                info.node_name == 'bag_record'
                for info in node.get_subscriptions_info_by_topic(t))]
            if not missing:
                return
            if time.monotonic() > deadline:
                raise ChainError(f'the recorder did not subscribe to {", ".join(missing)} '
                                 f'within {NODE_START_TIMEOUT:.0f} s')
            self.supervise()
            self._client.spin(0.05)

    # -- session ----------------------------------------------------------------------
    def run(self) -> Path:
        """Play the session through the chain; returns the recorded bag."""
        from rov_teleop_bringup.chain_client import VehicleClient
        cfg = self.config
        self.check_inputs()
        if self.bag_path.exists():
            shutil.rmtree(self.bag_path)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.take_domain()
        self.progress(f'ROS domain {self.domain_id} ({self.domain_source})')
        player = None
        recorder = None
        try:
            if cfg.tether and cfg.connection is None:
                self.start_tether()
                # From here the runner's thread, its ROS client and every process it
                # starts are the topside (the vehicle is started into its own namespace).
                self.tether.enter_topside()
            self.progress('starting nodes' + (' (composed)' if cfg.composed else ''))
            self.start_nodes()
            if cfg.console_port is not None:
                self.progress(f'operator console: {self.start_console()}')
            recorder = Process('bag_record', [
                executable('rov_bag_tools', 'bag_record'), '--out', str(self.bag_path),
                '--topics', *RECORDED_TOPICS,
                *(['--ros-args', '-p', 'use_sim_time:=true'] if self.sim_time else [])],
                self.log_dir / 'bag_record.log', self.env)
            self.processes.append(recorder)
            self._client = VehicleClient(
                BRIDGE, domain_id=self.domain_id,
                watch_source='landmark_node' if 'landmark_node' in self.node_names else None)
            self.prepare_vehicle()
            self.wait_for_recorder()
            self.progress(f'playing {cfg.session.name} at rate {cfg.rate}')
            if self.relay is not None:
                if self.tether_later:
                    self.relay.switch_profile(self.tether_later)
                self.relay.restart_schedule()  # outages count from the session's start
            player_log = self.log_dir / 'bag_play.log'
            with open(player_log, 'w') as log:
                player = subprocess.Popen(
                    [executable('rov_bag_tools', 'bag_play'), str(cfg.session),
                     # On simulated time the simulator runs at the rate and the
                     # player follows its clock.
                     *(['--sim-clock', '--rate', '1'] if self.sim_time
                       else ['--rate', str(cfg.rate)]),
                     '--restamp', '--wait-timeout', str(NODE_START_TIMEOUT),
                     *(['--loop'] if cfg.loop else []),
                     *(['--wait-for', *(f'{t}={subscribers_to_wait_for(t)}'
                                        for t in self.played)] if self.played else []),
                     *(['--topics', *cfg.play_topics] if cfg.play_topics else []),
                     # Every played camera frame is processed, however slow the machine:
                     # the next one waits for the landmarks of the last (PACE_ANSWER).
                     *(['--pace', *(f'{t}={PACE_ANSWER}' for t in self.images)]
                       if self.images else [])],
                    stdout=log if cfg.quiet else None,
                    stderr=subprocess.STDOUT if cfg.quiet else None,
                    stdin=subprocess.DEVNULL, env={**os.environ, **self.env,
                                                   **self.player_env()},
                    # Its own session, as every node has (rov_common.processes): with
                    # autogroup scheduling the player otherwise shares one CPU share with
                    # whatever started the run (a test session's workers), and an input
                    # late by joy_timeout disengages the chain (docs/benchmarks.md).
                    start_new_session=True, preexec_fn=end_with_parent)
                ended = False
                while player.poll() is None:
                    if self._end_session.is_set() and not ended:
                        player.send_signal(signal.SIGINT)  # bag_play ends as at the end
                        ended = True
                    self.supervise()
                    self._client.spin(SUPERVISE_PERIOD)
            if player.returncode != 0 and not ended:
                raise ChainError(f'bag_play failed ({player.returncode}):\n'
                                 f'{player_log.read_text(errors="replace")[-3000:]}')
            deadline = time.monotonic() + cfg.tail / cfg.rate  # tail: session seconds
            while time.monotonic() < deadline:
                self.supervise()
                self._client.spin(min(SUPERVISE_PERIOD, max(0.0, deadline - time.monotonic())))
        finally:
            self._taking_down = True
            phases = StopPhases()
            # The operator input stops first (the player publishes nothing once it has the
            # SIGINT); the commands go neutral on its loss while the player exits.
            if player is not None and player.poll() is None:
                player.send_signal(signal.SIGINT)
                self.wait_neutral()
                phases.done('neutral')
                try:
                    player.wait(max(0.0, phases.start + STOP_PLAYER - time.monotonic()))
                except subprocess.TimeoutExpired:
                    player.kill()
                    player.wait()
                phases.done('player')
            if self._client is not None:
                self._client.close()
                self._client = None
                phases.done('client')
            self.stop(phases)
            self.release_domain()
            self.progress(phases.text())
        if self.bridge_respawns:
            self.progress(f'{BRIDGE} was respawned {self.bridge_respawns} time(s)')
        if not (self.bag_path / 'metadata.yaml').is_file():
            raise ChainError(f'the recorder left no bag at {self.bag_path}:\n'
                             f'{recorder.tail()}')
        return self.bag_path

    @functools.cached_property
    def node_names(self) -> list[str]:
        """Return the names of the chain's nodes this run starts."""
        return [node.name for node in self.launched()]

    def start_tether(self) -> None:
        from rov_tether.main_job import DDS_ENV, MainJobTether
        from rov_tether.rig import bridge_params_for
        thin = bridge_params_for(self.config.tether)
        if thin:  # a modem-like link: the bridge's thin profile, with what fits in it
            self.config.extra_params.setdefault(BRIDGE, {}).update(thin)
        # A vehicle on a modem has its telemetry set for it before the dive; rov_sim starts
        # with its full streams, so the bridge sets them over a clean tether first and the
        # link becomes the modem when the session starts (docs/tether.md).
        self.tether_later = self.config.tether if thin else None
        try:
            self.tether = MainJobTether(self.config.tether, self.log_dir,
                                        composed=self.config.composed,
                                        loopback=self.config.tether_loopback,
                                        first_profile='clean' if thin else None).start()
        except (RuntimeError, OSError) as err:
            raise ChainError(f'the tether could not be set up: {err}') from None
        self.relay = self.tether.relay
        if self.tether.mode == 'namespaces':
            # The runner's own ROS client joins the graph across the veth too.
            self._saved_env = {k: os.environ.get(k) for k in DDS_ENV}
            os.environ.update(DDS_ENV)
        for name in self.tether.swept:
            self.progress(f'tether: removed {name}, left by a run that did not clean up')
        self.progress(f'tether {self.config.tether} {self.tether.describe()}')

    def wait_neutral(self) -> None:
        """Give the mapping node the time to go neutral on its lost input (STOP_NEUTRAL)."""
        client = self._client
        deadline = time.monotonic() + STOP_NEUTRAL
        while client is not None and client.engaged is not False and \
                time.monotonic() < deadline:
            client.spin(0.05)

    def stop(self, phases: StopPhases | None = None) -> None:
        """Stop every node at once, then the recorder, then the tether."""
        self._taking_down = True
        phases = phases or StopPhases()
        # Recorder last, so it sees the neutral commands the nodes send as they stop.
        stop_all([p for p in self.processes if p.name != 'bag_record'], STOP_NODES)
        phases.done('nodes')
        stop_all([p for p in self.processes if p.name == 'bag_record'], STOP_RECORDER)
        phases.done('recorder')
        if self.tether is not None and self.tether_counters is None:
            self.tether_counters = self.tether.stop()  # leaves and removes the namespaces
            phases.done('tether')
            for key, value in getattr(self, '_saved_env', {}).items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value


def stderr_progress(text: str) -> None:
    print(f'[chain] {text}', file=sys.stderr, flush=True)
