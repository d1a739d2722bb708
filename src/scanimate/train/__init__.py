"""scanimate.train"""
