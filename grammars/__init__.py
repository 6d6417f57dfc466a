"""Lark grammars of redundpost, shipped as package data (``redundpost.grammars``)."""
