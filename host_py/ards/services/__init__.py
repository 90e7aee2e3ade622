"""Long-running services shared by the lockstep and the rig runtimes (vision, logging)."""
