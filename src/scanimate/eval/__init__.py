"""scanimate.eval"""
