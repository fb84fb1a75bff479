"""GL utilities: the context, framebuffers, the shader loader and the constants it defines, timing, uniform setters."""
