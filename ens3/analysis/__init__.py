"""Analysis of runs and networks: pictures (run, network, activity, paths), hand edits, lesions.

Used by ens3/cli/analysis_commands.py; the queries they draw on are the store's read API (ens3/coordinator/store/sqlite.py).
"""
