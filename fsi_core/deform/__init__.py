"""fsi_core.deform"""
