"""From a session spec to running processes.

The run file, the node processes, the DDS domain, the start-up graph check and the summary. Each
node lives in a folder of its own; which nodes run is the table in
:mod:`hvroc_ros.graph`.
"""
