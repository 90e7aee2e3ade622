"""``ards up --config rig.toml``: the processes of a real rig (see deploy/RIG.md)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class VisionProcessConfig:
    stereo: str = "cv:0,1"  # camera spec: cv:LEFT,RIGHT (device index or path) or shm:NAME
    calib: str = "/etc/ards/mscs.yaml"
    detector_config: str = ""  # "" = the shipped detector.toml
    rate_hz: float = field(default=20.0, metadata={"min": 1.0})


@dataclass
class SupervisorProcessConfig:
    overview: str = "cv:2"
    overview_calib: str = "/etc/ards/overview.json"
    workflow_config: str = ""  # "" = the paper's values
    model: str = ""  # "" = the shipped completion CNN
    wait_for_start: bool = True  # the operator starts the trial (g, or SUPERVISOR_COMMAND start)


@dataclass
class CommandConfig:
    command: list[str] = field(default_factory=list)  # [] = not started by `ards up`


@dataclass
class OperatorPageConfig:
    enabled: bool = True
    bind: str = "127.0.0.1"  # "0.0.0.0" serves the rig's LAN too (the token still applies)
    port: int = field(default=8765, metadata={"min": 0, "max": 65535})  # 0 = a free port


@dataclass
class ArmBackendConfig:
    # "command": [arm_bridge].command runs the bridge; "ros": `ards arm-bridge` to a
    # SmartArmStack driver over ROS 1 (the lab's ROS master, from ROS_MASTER_URI).
    backend: str = field(default="command", metadata={"choices": ("command", "ros")})
    robot: str = ""  # robot model TOML; "" = deploy/rig/robot_cvr038.toml
    prefix: str = "/arm1"  # the driver's topic prefix
    spindle_topic: str = "/ards/spindle"
    config: str = ""  # `ards arm-bridge --config` ([guard], [control])


@dataclass
class RigConfig:
    lcm_url: str = "udpm://239.255.76.67:7667?ttl=1"
    channel_suffix: str = ""
    # The rig's key (`ards keygen`, mode 0600), the same file as the Pi's; --key-file overrides.
    # There is no TOML switch for --insecure: a bench setting must not live in a rig's config.
    key_file: str = "/etc/ards/rig.key"
    out_dir: str = "runs"
    vision: VisionProcessConfig = field(default_factory=VisionProcessConfig)
    supervisor: SupervisorProcessConfig = field(default_factory=SupervisorProcessConfig)
    operator: OperatorPageConfig = field(default_factory=OperatorPageConfig)
    # The arm bridge speaks ARM_COMMAND / ARM_STATE to the robot (deploy/RIG.md has the contract).
    arm_bridge: CommandConfig = field(default_factory=CommandConfig)
    arm: ArmBackendConfig = field(default_factory=ArmBackendConfig)
    # The sampler normally runs on the Pi under systemd; give a command to run it here instead.
    sampler: CommandConfig = field(default_factory=CommandConfig)
