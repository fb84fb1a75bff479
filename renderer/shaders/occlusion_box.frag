// Occlusion tests write nothing: the samples-passed query counts what passes the depth test.
void main() {}
