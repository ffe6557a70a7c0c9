"""What a run becomes for a reader: documents and their renderers, the figures.

Nothing is imported here (``fjrm-cg --help`` loads no study): import the modules.
"""
