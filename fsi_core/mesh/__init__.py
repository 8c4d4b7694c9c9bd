"""fsi_core.mesh"""
