"""mcc_drake.sim"""
