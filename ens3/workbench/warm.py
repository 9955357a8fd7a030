"""Imported by the workbench's fork server (``work.PRELOAD``): loads every simulator kernel
once there (``worker.evaluate.warm_up``), so each episode process forked from it starts with
them loaded instead of spending a second or two loading numba's cache."""

from ens3.worker.evaluate import warm_up

warm_up()
