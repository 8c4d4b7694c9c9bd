"""fsi_core.analysis"""
