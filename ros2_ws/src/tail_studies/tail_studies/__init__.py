"""Parameter studies of the twin-tail model at scale, on Dask.

A study is a named grid or random design over plant parameters, excitation, control law and gains,
initial conditions and seeds, measured per point; it runs in chunks on an embedded LocalCluster or an
existing Dask cluster into a resumable Parquet table. dask, distributed, pandas and pyarrow come from
requirements.txt.
"""
