"""The operator's view: a live page of the rig (``ards up``) and of a recorded run (``ards view``).

* ``state``: everything the page shows, kept append-only and queried at a time ``t``, so the live
  page (``t`` = now) and a recorded log (``t`` = the slider) share one code path;
* ``preview``: the small stereo preview the vision process writes (images never go on LCM);
* ``server``: the aiohttp server (one page, one WebSocket, a token on every request) that
  subscribes on LCM like any other process and sends operator commands through ``Bus``;
* ``logview``: a recorded LCM log loaded into the same state, for ``ards view LOG``.
"""
