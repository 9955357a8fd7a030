"""The workbench: ``ens3 ui`` — runs, live curves, steering, the network editor and the robot
thinking, in a browser (docs/workbench.md).

A thin Starlette app (``app``) over read-only store queries (``queries``), the same episode
loop as ``ens3 replay --trace`` (``episodes``), the same status and control messages as
``ens3 status`` / ``ens3 set`` (``live``). The front end is plain HTML and ES modules in
``static/``: no build step.
"""
