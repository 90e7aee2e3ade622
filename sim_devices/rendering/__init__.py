"""What the simulated cameras see: the stereo (MSCS) and overview renderers and their scenes.

One job per module (``sim_devices/README.md`` lists them): the MSCS rig and its ray geometry
(``mscs_rig``), the scene grid (``task_grid``), textures and noise (``textures``), the drill bit
(``drill``), the stereo renderer (``stereo``) and its ground-truth depth (``ground_truth``),
test scenes (``groove_scene``, ``chessboard``); the overview camera (``overview_camera``), the
egg's look (``overview_look``), the overview renderer (``overview_renderer``), completion states
(``completion_states``) and labelled frames for datasets (``labelled_frames``).
"""
