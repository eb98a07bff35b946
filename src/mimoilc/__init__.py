"""mimoilc"""
