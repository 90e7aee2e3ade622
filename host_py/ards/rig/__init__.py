"""The rig runtime: the supervisor, the vision service and the simulated or real devices as
separate processes over LCM, the launcher that starts and watches them, and replay."""
