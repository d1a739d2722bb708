"""scanimate.data"""
