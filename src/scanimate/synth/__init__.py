"""scanimate.synth"""
