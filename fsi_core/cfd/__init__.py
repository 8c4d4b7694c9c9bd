"""fsi_core.cfd"""
