"""mcc_drake.models"""
