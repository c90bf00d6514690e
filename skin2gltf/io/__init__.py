"""Readers and writers: the only modules that know file formats."""
