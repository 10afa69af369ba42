// jaxlm runtime: sampling a jaxlm lightmap (HLSL, Shader Model 4.0+). See docs/runtime.md;
// lightmap.glsl is the same code in GLSL, jaxlm.rendering.sampling its reference
// implementation in float32.
//
// Packed layouts ("optimized", "sorted"): Indirection (OUT/indirection.dds, R16G16_UINT, the
// ORIGINAL atlas size W x H, a Texture2D<uint2>) holds per original pixel the packed pixel
// (x, y). The four bilinear taps are taken in original-atlas space, each looked up through
// the indirection, the five maps of the chosen config read with Load (no filtering, no mips)
// and blended with the bilinear weights.
//
// Blocks layout ("blocks"): whole 4x4 blocks of the original atlas are shared. The
// indirection has one R16G16_UINT entry per block (ceil(W/4) x ceil(H/4)): the packed block
// (bx, by); original pixel (x, y) lives at packed pixel 4 * entry + (x & 3, y & 3). Same
// hand filtering as above; the original atlas size W x H is passed in (jaxlmSampleBlocks).
//
// Identity layout: no indirection; Sample the maps with a linear, clamp-addressed sampler at
// uv * identityUvScale (the maps are the baked atlas rounded up to multiples of 4:
// scale = (W / W', H / H')).
//
// Maps of one config: BC6H_UF16 lighting; dir as BC7_UNORM holding x*0.5+0.5, or
// BC6H_SF16 holding x: pass dirScale, dirOffset = (2, -1) or (1, 0).

// Valve's RNM basis in tangent space (x = tangent, y = bitangent, z = normal); the same
// numbers as jaxlm.baker.frames.RNM_TANGENT_SPACE.
static const float3 JAXLM_RNM_BASIS[3] = {
    float3( 0.81649661,  0.0,        0.57735026),
    float3(-0.40824822,  0.70710677, 0.57735026),
    float3(-0.40824822, -0.70710677, 0.57735026)};

struct JaxlmLightmap {
    float3 dir;   // toward the dominant light (blended, not renormalized; 0 where no light)
    float3 dom;   // its direct, shadowed irradiance
    float3 b0;    // irradiance along the three RNM basis normals
    float3 b1;
    float3 b2;
};

// Bilinear tap k (0..3) of uv in a size.x by size.y atlas: (x0 + (k & 1), y0 + (k >> 1)),
// clamped to the edge, with weight (1 - fx or fx) * (1 - fy or fy).
void jaxlmTap(float2 uv, int2 size, int k, out int2 texel, out float weight)
{
    float2 p = uv * float2(size) - 0.5;
    float2 base = floor(p);
    float2 f = p - base;
    int2 o = int2(k & 1, k >> 1);
    texel = clamp(int2(base) + o, int2(0, 0), size - 1);
    weight = (o.x == 1 ? f.x : 1.0 - f.x) * (o.y == 1 ? f.y : 1.0 - f.y);
}

// A packed layout: the five maps at lightmap UV `uv`, filtered through the indirection.
JaxlmLightmap jaxlmSampleIndirect(float2 uv, Texture2D<uint2> indirection,
                                  Texture2D<float3> dirMap, Texture2D<float3> domMap,
                                  Texture2D<float3> b0Map, Texture2D<float3> b1Map,
                                  Texture2D<float3> b2Map, float dirScale, float dirOffset)
{
    uint width, height;
    indirection.GetDimensions(width, height);
    int2 size = int2(width, height);
    JaxlmLightmap r = (JaxlmLightmap)0;
    [unroll] for (int k = 0; k < 4; ++k) {
        int2 texel;
        float w;
        jaxlmTap(uv, size, k, texel, w);
        int3 packed = int3(indirection.Load(int3(texel, 0)), 0);
        r.dir += w * dirMap.Load(packed);
        r.dom += w * domMap.Load(packed);
        r.b0 += w * b0Map.Load(packed);
        r.b1 += w * b1Map.Load(packed);
        r.b2 += w * b2Map.Load(packed);
    }
    r.dir = r.dir * dirScale + dirOffset;   // the weights sum to 1: decoding after blending is exact
    return r;
}

// The blocks layout: the five maps at lightmap UV `uv`, filtered through the per-block
// indirection of an atlasSize (W x H) original atlas.
JaxlmLightmap jaxlmSampleBlocks(float2 uv, int2 atlasSize, Texture2D<uint2> blockIndirection,
                                Texture2D<float3> dirMap, Texture2D<float3> domMap,
                                Texture2D<float3> b0Map, Texture2D<float3> b1Map,
                                Texture2D<float3> b2Map, float dirScale, float dirOffset)
{
    JaxlmLightmap r = (JaxlmLightmap)0;
    [unroll] for (int k = 0; k < 4; ++k) {
        int2 texel;
        float w;
        jaxlmTap(uv, atlasSize, k, texel, w);
        int3 packed = int3(int2(blockIndirection.Load(int3(texel >> 2, 0))) * 4 + (texel & 3), 0);
        r.dir += w * dirMap.Load(packed);
        r.dom += w * domMap.Load(packed);
        r.b0 += w * b0Map.Load(packed);
        r.b1 += w * b1Map.Load(packed);
        r.b2 += w * b2Map.Load(packed);
    }
    r.dir = r.dir * dirScale + dirOffset;
    return r;
}

// The identity layout: hardware bilinear (linear filter, clamp addressing) of the maps.
JaxlmLightmap jaxlmSampleIdentity(float2 uv, float2 identityUvScale, SamplerState linearClamp,
                                  Texture2D<float3> dirMap, Texture2D<float3> domMap,
                                  Texture2D<float3> b0Map, Texture2D<float3> b1Map,
                                  Texture2D<float3> b2Map, float dirScale, float dirOffset)
{
    float2 st = uv * identityUvScale;
    JaxlmLightmap r;
    r.dir = dirMap.SampleLevel(linearClamp, st, 0) * dirScale + dirOffset;
    r.dom = domMap.SampleLevel(linearClamp, st, 0);
    r.b0 = b0Map.SampleLevel(linearClamp, st, 0);
    r.b1 = b1Map.SampleLevel(linearClamp, st, 0);
    r.b2 = b2Map.SampleLevel(linearClamp, st, 0);
    return r;
}

// Half-Life 2's RNM weights for a tangent-space normal (float3(0, 0, 1) without a normal
// map: 1/3 each): saturate(n . B_k)^2, normalized.
float3 jaxlmRnmWeights(float3 normalTS)
{
    float3 dp = saturate(float3(dot(normalTS, JAXLM_RNM_BASIS[0]), dot(normalTS, JAXLM_RNM_BASIS[1]),
                                dot(normalTS, JAXLM_RNM_BASIS[2])));
    dp *= dp;
    float total = dp.x + dp.y + dp.z;
    return total > 0.0 ? dp / total : (1.0 / 3.0).xxx;
}

// The diffuse lightmap lighting of a pixel: the three basis irradiances blended by the RNM
// weights of its tangent-space normal.
float3 jaxlmShade(JaxlmLightmap l, float3 normalTS)
{
    float3 w = jaxlmRnmWeights(normalTS);
    return w.x * l.b0 + w.y * l.b1 + w.z * l.b2;
}
