"""fsi_core.interpolation"""
