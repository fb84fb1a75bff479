// Depth-only passes (shadow maps): nothing but the depth the rasteriser writes.
void main() {}
