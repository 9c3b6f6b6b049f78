"""mcc_drake.diagrams"""
