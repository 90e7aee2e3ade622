"""The arm bridge (docs/arm_bridge.md): ARM_COMMAND/ARM_STATE to a robot driver; kinematics and
the task-space controller, the arm-side guard, the driver transports (ROS 1 first)."""
