"""Run folders: durable files, the owner lock, the HDF5 record, the writer and the reader."""
