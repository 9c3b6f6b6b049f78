"""mcc_drake.hardware"""
