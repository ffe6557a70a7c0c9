"""What crosses the disk: scenario and URDF files read safely, outputs written whole, run folders.

Nothing is imported here (``fjrm-cg --help`` loads no study): import the modules.
"""
