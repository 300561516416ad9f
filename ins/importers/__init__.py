"""Importers: other people's recordings (RTKLIB, KF-GINS, CSV) into the project's data model.

Each reader returns :class:`~ins.types.ImuBatch` / :class:`~ins.types.GnssFix` lists in SI and the
IMU's own axes; ``ins-import`` writes them to the project's MCAP log with the mounting as metadata.
"""
