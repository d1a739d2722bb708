"""scanimate.render"""
