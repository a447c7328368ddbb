"""From a session spec to running processes.

The run file, the node processes, the DDS domain, the start-up graph check and the summary. The
pure node-side logic is in :mod:`hvroc_ros.session`; which nodes run is the table in
:mod:`hvroc_ros.graph`.
"""
