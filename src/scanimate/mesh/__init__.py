"""scanimate.mesh"""
