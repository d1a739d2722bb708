"""scanimate.nets"""
