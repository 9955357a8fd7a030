"""Analysis of runs and networks: pictures (run, network, activity, paths), hand edits, lesions.

Used by cli/analysis.py; the queries they draw on are the store's read API (coordinator/store.py).
"""
