"""What a run leaves behind: history, checkpoints, dumps, VTU files and pictures (output),
the report pages (report) and progress on the terminal (progress).
"""
