"""mcc_drake.analysis"""
