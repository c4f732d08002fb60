# Modules are removed instead of added (fault injection).
name: subtractive
